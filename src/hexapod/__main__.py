from hexapod.app.cli import main

raise SystemExit(main())
