"""The drivers layer (with `hexapod.pca9685` beside it): the servo array on its boards, and the bus seam."""
