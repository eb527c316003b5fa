// A client of the Foxglove WebSocket protocol built on Foxglove's own @foxglove/ws-protocol
// (FoxgloveClient) over the `ws` package: what supervisor/tests/live.rs connects to a running
// `puma-supervisor run --live` with.
//
//   node client.js URL OUT.json [--topics /a,/b] [--max N] [--seconds S] [--stall-after N]
//
// It connects (retrying until the server is up, at most --seconds), records the serverInfo and
// the advertised channels, subscribes to --topics (default /joint_states; "all" for every
// channel), and keeps every message it receives (topic, timestamp, the JSON payload) until the
// server closes, --max messages have come, or --seconds have passed. --stall-after N: after N
// messages it stops reading its socket (a stalled viewer), and waits for the server to drop it.
// It writes OUT.json: { serverInfo, channels, messages: [{topic, timestamp, data}], closed,
// stalled, received } and prints one line.

"use strict";
const fs = require("fs");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

function parseArgs(argv) {
  const [url, out, ...rest] = argv;
  if (!url || !out) {
    console.error("usage: node client.js URL OUT.json [--topics /a,/b|all] [--max N] [--seconds S] [--stall-after N]");
    process.exit(2);
  }
  const opts = { url, out, topics: ["/joint_states"], max: Infinity, seconds: 60, stallAfter: null };
  for (let i = 0; i < rest.length; i += 2) {
    const [k, v] = [rest[i], rest[i + 1]];
    if (k === "--topics") opts.topics = v === "all" ? null : v.split(",");
    else if (k === "--max") opts.max = Number(v);
    else if (k === "--seconds") opts.seconds = Number(v);
    else if (k === "--stall-after") opts.stallAfter = Number(v);
    else {
      console.error(`unknown option ${k}`);
      process.exit(2);
    }
  }
  return opts;
}

const opts = parseArgs(process.argv.slice(2));
const started = Date.now();
const result = { serverInfo: null, channels: [], messages: [], closed: false, stalled: false, received: 0 };
const decoder = new TextDecoder();
let done = false;

function finish(why) {
  if (done) return;
  done = true;
  fs.writeFileSync(opts.out, JSON.stringify(result));
  console.log(
    `live client: ${why}; ${result.channels.length} channel(s) advertised, ${result.received} message(s) received` +
      (result.stalled ? " (stalled on purpose)" : ""),
  );
  process.exit(0);
}

setTimeout(() => finish(`${opts.seconds} s passed`), opts.seconds * 1000);

function connect() {
  const ws = new WebSocket(opts.url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  let opened = false;
  const client = new FoxgloveClient({ ws });
  const topicOf = new Map();
  client.on("open", () => {
    opened = true;
  });
  client.on("error", () => {});
  client.on("serverInfo", (info) => {
    result.serverInfo = info;
  });
  client.on("advertise", (channels) => {
    for (const ch of channels) {
      result.channels.push(ch);
      if (opts.topics === null || opts.topics.includes(ch.topic)) {
        const sub = client.subscribe(ch.id);
        topicOf.set(sub, ch.topic);
      }
    }
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    result.received += 1;
    if (opts.stallAfter === null) {
      result.messages.push({
        topic: topicOf.get(subscriptionId),
        timestamp: timestamp.toString(),
        data: JSON.parse(decoder.decode(data)),
      });
    }
    if (opts.stallAfter !== null && result.received >= opts.stallAfter && !result.stalled) {
      // A viewer that stops reading: the server must drop it, not wait for it.
      result.stalled = true;
      ws._socket.pause();
      setTimeout(() => {
        ws._socket.resume();
      }, opts.seconds * 1000);
    }
    if (result.received >= opts.max) {
      ws.close();
      finish(`${opts.max} message(s) received`);
    }
  });
  client.on("close", () => {
    if (!opened && Date.now() - started < opts.seconds * 1000) {
      setTimeout(connect, 100);
      return;
    }
    result.closed = true;
    finish("the server closed the connection");
  });
}

connect();
