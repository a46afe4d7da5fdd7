// A Foxglove WebSocket client for the tests: @foxglove/ws-protocol's FoxgloveClient over the `ws` package.
//
//   node client.mjs ws://127.0.0.1:PORT '{"duration": 8, "fetch": ["package://..."], "publish": {...}}'
//
// Prints one JSON object per line: serverInfo, advertise, asset, msg (JSON channels; not with "quiet": true),
// published, summary.
// publish: {"wait_state": "standing", "linear_x": m/s, "angular_z": rad/s, "seconds": s, "rate_hz": Hz, "after": s}
// starts publishing Twist on /cmd_vel once /hexapod/state reports wait_state, for `seconds`, then stops
// publishing (without a last zero message: the robot must stop on its own). garbage_first: one malformed
// message before the first Twist.
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, planText] = process.argv.slice(2);
const plan = JSON.parse(planText ?? "{}");
const print = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");
const decoder = new TextDecoder();

const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });
const channels = new Map(); // subscription id → channel
const counts = {};
const tfTimes = [];
let publishing = null;

function finish(code = 0) {
  print({ event: "summary", counts, tf_recv_ms: tfTimes });
  client.close();
  process.exit(code);
}

setTimeout(() => finish(0), (plan.duration ?? 10) * 1000);
client.on("error", (error) => { print({ event: "error", message: String(error) }); finish(2); });
client.on("close", () => { print({ event: "closed" }); finish(3); });
client.on("serverInfo", (info) => {
  print({ event: "serverInfo", name: info.name, capabilities: info.capabilities, encodings: info.supportedEncodings });
  (plan.fetch ?? []).forEach((uri, i) => client.fetchAsset(uri, i + 1));
});
client.on("status", (status) => print({ event: "status", level: status.level, message: status.message }));
client.on("advertise", (list) => {
  print({ event: "advertise", channels: list.map((c) => ({ topic: c.topic, encoding: c.encoding, schemaName: c.schemaName })) });
  for (const channel of list) channels.set(client.subscribe(channel.id), channel);
});
client.on("fetchAssetResponse", (r) => {
  const uri = (plan.fetch ?? [])[r.requestId - 1];
  if (r.status === 0) print({ event: "asset", uri, ok: true, text: decoder.decode(r.data) });
  else print({ event: "asset", uri, ok: false, error: r.error });
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const channel = channels.get(subscriptionId);
  if (!channel) return;
  const recv = Date.now();
  counts[channel.topic] = (counts[channel.topic] ?? 0) + 1;
  if (channel.topic === "/tf") tfTimes.push(recv);
  if (channel.encoding !== "json" || channel.topic === "/robot_description") return;
  const body = JSON.parse(decoder.decode(data));
  if (!plan.quiet) print({ event: "msg", topic: channel.topic, recv_ms: recv, log_ns: String(timestamp), data: body });
  if (channel.topic === "/hexapod/state" && plan.publish && !publishing && body.state === plan.publish.wait_state) {
    startPublishing(plan.publish);
  }
});

function startPublishing(p) {
  publishing = { count: 0 };
  const id = client.advertise({ topic: "/cmd_vel", encoding: "json", schemaName: "geometry_msgs/msg/Twist" });
  const twist = JSON.stringify({ linear: { x: p.linear_x ?? 0, y: 0, z: 0 }, angular: { x: 0, y: 0, z: p.angular_z ?? 0 } });
  const bytes = new TextEncoder().encode(twist);
  if (p.garbage_first) client.sendMessage(id, new TextEncoder().encode("{not json"));
  const t0 = Date.now();
  publishing.first_ms = t0;
  const timer = setInterval(() => {
    if (Date.now() - t0 >= p.seconds * 1000) {
      clearInterval(timer);
      print({ event: "published", first_ms: publishing.first_ms, last_ms: publishing.last_ms, count: publishing.count });
      if (p.unadvertise) client.unadvertise(id);
      return;
    }
    client.sendMessage(id, bytes);
    publishing.count += 1;
    publishing.last_ms = Date.now();
  }, 1000 / (p.rate_hz ?? 10));
}
