#!/usr/bin/env node
// Watches a run live as Foxglove does, and fails unless every expected channel is advertised and
// delivers messages the viewer can show.
//
//   node live-client.js ws://127.0.0.1:PORT --topic /episodes [--topic ...] [--timeout-ms N]
//
// It connects with @foxglove/ws-protocol's FoxgloveClient (Foxglove's own client of its WebSocket
// protocol) over the `ws` package, with the subprotocol foxglove.websocket.v1; passes every
// advertised channel to Lichtblick's parseChannel (the viewer's; a channel it refuses is a topic
// the viewer drops), checks a foxglove.* channel's schema against @foxglove/schemas, subscribes to
// every channel, and checks each message it receives as check-record.js checks a file's: it
// parses, every field is declared with its type, every required field is there. It exits 0 once
// every --topic has delivered a message without problems (printing a line per topic), 1 with the
// problems and the topics still missing when --timeout-ms passes first.

"use strict";

const util = require("node:util");
const { checkValue, checkRequired, parseChannel, foxgloveSchemas } = require("./check-record.js");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

function usage(why) {
  console.error(`usage: live-client.js ws://HOST:PORT --topic /t [--topic ...] [--timeout-ms N]; ${why}`);
  process.exit(2);
}

const args = process.argv.slice(2);
const url = args.shift();
const expected = [];
let timeoutMs = 120000;
while (args.length > 0) {
  const a = args.shift();
  if (a === "--topic" && args.length > 0) expected.push(args.shift());
  else if (a === "--timeout-ms" && args.length > 0) timeoutMs = Number(args.shift());
  else usage(`unknown ${a}`);
}
if (url == undefined || !url.startsWith("ws://") || expected.length === 0) usage("missing arguments");

const problems = [];
const channels = new Map(); // channel id -> channel state
const bySubscription = new Map();
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });

function done(code) {
  for (const c of channels.values()) {
    console.log(`${c.topic}: ${c.schemaName}, ${c.count} messages, ${c.problems} with problems`);
  }
  const missing = expected.filter((t) => ![...channels.values()].some((c) => c.topic === t && c.good > 0));
  if (code !== 0 || missing.length > 0) {
    for (const p of problems.slice(0, 20)) console.error(`PROBLEM ${p}`);
    if (missing.length > 0) console.error(`PROBLEM no valid message on ${missing.join(", ")}`);
    code = 1;
  } else {
    console.log(`live: ${expected.length} topics received, ${channels.size} advertised`);
  }
  process.exit(code);
}

const timer = setTimeout(() => {
  problems.push(`timed out after ${timeoutMs} ms`);
  done(1);
}, timeoutMs);

function finishedIfComplete() {
  if (problems.length > 0) {
    clearTimeout(timer);
    done(1);
  }
  const complete = expected.every((t) => [...channels.values()].some((c) => c.topic === t && c.good > 0));
  if (complete && problems.length === 0) {
    clearTimeout(timer);
    client.close();
    done(0);
  }
}

client.on("open", () => {
  if (ws.protocol !== FoxgloveClient.SUPPORTED_SUBPROTOCOL) {
    problems.push(`the server answered subprotocol ${util.inspect(ws.protocol)}`);
  }
});
client.on("error", (e) => {
  problems.push(`client error: ${e?.message ?? e}`);
  done(1);
});
client.on("close", () => {
  problems.push("the server closed the connection");
  done(1);
});
client.on("status", (s) => problems.push(`server status ${s.level}: ${s.message}`));
client.on("advertise", (list) => {
  for (const ch of list) {
    if (channels.has(ch.id)) {
      problems.push(`channel ${ch.id} advertised twice`);
      continue;
    }
    const schema = { name: ch.schemaName, encoding: ch.schemaEncoding, data: new TextEncoder().encode(ch.schema) };
    let parsed;
    try {
      parsed = parseChannel({ messageEncoding: ch.encoding, schema });
    } catch (error) {
      problems.push(`topic ${ch.topic}: the viewer drops it: ${error.message}`);
      continue;
    }
    const jsonSchema = JSON.parse(ch.schema);
    if (ch.schemaName.startsWith("foxglove.")) {
      const published = foxgloveSchemas[ch.schemaName.slice("foxglove.".length)];
      if (!util.isDeepStrictEqual(jsonSchema, published)) {
        problems.push(`topic ${ch.topic}: ${ch.schemaName} differs from @foxglove/schemas'`);
      }
    }
    const c = { topic: ch.topic, schemaName: ch.schemaName, parsed, jsonSchema, count: 0, good: 0, problems: 0 };
    channels.set(ch.id, c);
    bySubscription.set(client.subscribe(ch.id), c);
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const c = bySubscription.get(subscriptionId);
  if (c == undefined) {
    problems.push(`a message of unknown subscription ${subscriptionId}`);
    return;
  }
  c.count += 1;
  const at = `${c.topic} #${c.count} (log time ${timestamp} ns)`;
  let value;
  try {
    value = c.parsed.deserialize(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  } catch (error) {
    problems.push(`${at}: does not parse: ${error.message}`);
    c.problems += 1;
    return;
  }
  const found = [];
  checkValue(c.parsed.datatypes, c.schemaName, value, at, found);
  checkRequired(c.jsonSchema, value, at, found);
  if (found.length > 0) {
    c.problems += 1;
    problems.push(...found.slice(0, 3));
  } else {
    c.good += 1;
  }
  finishedIfComplete();
});
