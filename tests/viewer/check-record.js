#!/usr/bin/env node
// Opens a run's record (run.mcap) as Lichtblick, the open-source continuation of Foxglove Studio,
// opens a file, and fails on anything the viewer would drop or could not show.
//
//   node check-record.js FILE.mcap [--path /topic.field[0].field ...]
//
// What it does, in the viewer's order (tests/viewer/README.md):
// 1. reads the file with @mcap/core's McapIndexedReader and the viewer's own decompressors
//    (lichtblick-mcap-support/decompressHandlers.ts), every CRC checked;
// 2. passes every channel to the viewer's parseChannel (lichtblick-mcap-support/parseChannel.ts,
//    which calls parseJsonSchema.ts), as McapIndexedIterableSource.initialize does: a channel
//    whose schema it refuses is a topic the viewer drops, with the error it shows;
// 3. deserializes every message with the parsed channel's deserializer, and checks that the
//    message is what the datatypes parseChannel made say: every field it holds is declared, of
//    the declared type (no null, no undeclared map key that a panel would not offer), and every
//    field the JSON schema requires is present;
// 4. checks that a channel named foxglove.* has exactly the JSON schema that @foxglove/schemas
//    publishes under that name (what the 3D panel is built for);
// 5. resolves each --path (a plot path: /topic then .field and [index] steps) against the
//    topic's datatypes, and requires a number at that path in at least one message.
//
// Prints one line per topic and a closing line; exits 1 with every problem on stderr.

"use strict";

const fs = require("node:fs");
const path = require("node:path");
const util = require("node:util");

// The vendored viewer sources are TypeScript: compiled as they are required.
const ts = require("typescript");
require.extensions[".ts"] = (module, filename) => {
  const source = fs.readFileSync(filename, "utf8");
  const out = ts.transpileModule(source, {
    compilerOptions: {
      module: ts.ModuleKind.CommonJS,
      target: ts.ScriptTarget.ES2022,
      esModuleInterop: true,
    },
    fileName: filename,
  });
  module._compile(out.outputText, filename);
};

const { McapIndexedReader } = require("@mcap/core");
const foxgloveSchemas = require("@foxglove/schemas/jsonschema");
const { parseChannel } = require("./lichtblick-mcap-support/parseChannel.ts");
const { loadDecompressHandlers } = require("./lichtblick-mcap-support/decompressHandlers.ts");

/** A file as @mcap/core's IReadable. */
class FileReadable {
  constructor(handle, size) {
    this.handle = handle;
    this.bytes = BigInt(size);
  }
  async size() {
    return this.bytes;
  }
  async read(offset, length) {
    const buf = new Uint8Array(Number(length));
    let done = 0;
    while (done < buf.length) {
      const { bytesRead } = await this.handle.read(buf, done, buf.length - done, Number(offset) + done);
      if (bytesRead === 0) {
        throw new Error(`short read at ${offset}`);
      }
      done += bytesRead;
    }
    return buf;
  }
}

function kind(v) {
  if (v === null) return "null";
  if (Array.isArray(v)) return "array";
  if (v instanceof Uint8Array) return "bytes";
  return typeof v;
}

/** Whether `v` is a value of the datatype field `f` (one element when f is an array). */
function scalarFits(f, v) {
  switch (f.type) {
    case "bool":
      return typeof v === "boolean";
    case "string":
      return typeof v === "string";
    case "float64":
      return typeof v === "number";
    case "int32":
      return Number.isInteger(v);
    case "uint32":
    case "uint8":
      return Number.isInteger(v) && v >= 0;
    default:
      return false;
  }
}

/** Problems of `value` against datatype `typeName` of `datatypes`, at `at`. */
function checkValue(datatypes, typeName, value, at, problems) {
  const def = datatypes.get(typeName);
  if (def == undefined) {
    problems.push(`${at}: no datatype ${typeName}`);
    return;
  }
  if (kind(value) !== "object") {
    problems.push(`${at}: ${kind(value)} where the schema has an object (${typeName})`);
    return;
  }
  const fields = new Map(def.definitions.filter((f) => f.isConstant !== true).map((f) => [f.name, f]));
  for (const [name, v] of Object.entries(value)) {
    const f = fields.get(name);
    const here = `${at}.${name}`;
    if (f == undefined) {
      problems.push(`${here}: not in the schema (the viewer's panels would not offer it)`);
      continue;
    }
    if (f.isArray === true) {
      if (f.type === "uint8" && v instanceof Uint8Array) continue;
      if (!Array.isArray(v)) {
        problems.push(`${here}: ${kind(v)} where the schema has an array`);
        continue;
      }
      v.forEach((x, i) => checkOne(datatypes, f, x, `${here}[${i}]`, problems));
    } else {
      checkOne(datatypes, f, v, here, problems);
    }
  }
}

function checkOne(datatypes, f, v, at, problems) {
  if (f.isComplex === true) {
    checkValue(datatypes, f.type, v, at, problems);
  } else if (!scalarFits(f, v)) {
    problems.push(`${at}: ${util.inspect(v)} is not a ${f.type}`);
  }
}

/** Problems of required fields missing in `value`, walking the JSON schema itself. */
function checkRequired(schema, value, at, problems) {
  if (schema == undefined || value == undefined) return;
  if (schema.type === "object" && kind(value) === "object") {
    for (const name of schema.required ?? []) {
      if (!(name in value)) problems.push(`${at}: required field ${name} is missing`);
    }
    for (const [name, sub] of Object.entries(schema.properties ?? {})) {
      if (name in value) checkRequired(sub, value[name], `${at}.${name}`, problems);
    }
  } else if (schema.type === "array" && Array.isArray(value)) {
    value.forEach((x, i) => checkRequired(schema.items, x, `${at}[${i}]`, problems));
  }
}

function deepEqual(a, b) {
  return util.isDeepStrictEqual(a, b);
}

/** A plot path split into its topic and steps: {field} or {index}. */
function parsePath(p) {
  const m = /^(\/[A-Za-z0-9_/]*?)((?:\.[A-Za-z_][A-Za-z0-9_]*|\[\d+\])+)$/.exec(p);
  if (m == undefined) return undefined;
  const steps = [];
  for (const s of m[2].match(/\.[A-Za-z_][A-Za-z0-9_]*|\[\d+\]/g)) {
    steps.push(s.startsWith(".") ? { field: s.slice(1) } : { index: Number(s.slice(1, -1)) });
  }
  return { topic: m[1], steps };
}

/** The datatype field a plot path ends on, or a reason it has none. */
function resolveType(datatypes, rootType, steps) {
  let type = rootType;
  let field;
  let indexed = true;
  for (const s of steps) {
    if (s.field != undefined) {
      if (field != undefined && field.isArray === true && !indexed) {
        return { error: `.${s.field} after the array ${field.name} without an index` };
      }
      if (field != undefined && field.isComplex !== true) {
        return { error: `.${s.field} inside ${field.name}, a ${field.type}` };
      }
      const def = datatypes.get(type);
      field = def?.definitions.find((f) => f.name === s.field && f.isConstant !== true);
      if (field == undefined) return { error: `no field ${s.field} in ${type}` };
      type = field.type;
      indexed = false;
    } else {
      if (field == undefined || field.isArray !== true || indexed) {
        return { error: `[${s.index}] on ${field?.name ?? "the message"}, not an array` };
      }
      indexed = true;
    }
  }
  if (field == undefined) return { error: "no field" };
  if (field.isComplex === true || (field.isArray === true && !indexed)) {
    return { error: `${field.name} is not a single value` };
  }
  if (!["float64", "int32", "uint32", "uint8", "bool"].includes(field.type)) {
    return { error: `${field.name} is a ${field.type}, not a number` };
  }
  return { field };
}

function valueAt(msg, steps) {
  let v = msg;
  for (const s of steps) {
    if (v == undefined) return undefined;
    v = s.field != undefined ? v[s.field] : v[s.index];
  }
  return v;
}

async function main() {
  const args = process.argv.slice(2);
  const file = args.shift();
  const paths = [];
  while (args.length > 0) {
    const a = args.shift();
    if (a === "--path" && args.length > 0) {
      paths.push(args.shift());
    } else {
      console.error(`usage: check-record.js FILE.mcap [--path /topic.field ...]; unknown ${a}`);
      process.exit(2);
    }
  }
  if (file == undefined) {
    console.error("usage: check-record.js FILE.mcap [--path /topic.field ...]");
    process.exit(2);
  }
  const problems = [];
  const handle = await fs.promises.open(file, "r");
  const { size } = await handle.stat();
  const reader = await McapIndexedReader.Initialize({
    readable: new FileReadable(handle, size),
    decompressHandlers: await loadDecompressHandlers(),
  });

  // As McapIndexedIterableSource.initialize: a channel parseChannel refuses is dropped.
  const channels = new Map();
  for (const channel of reader.channelsById.values()) {
    const schema = reader.schemasById.get(channel.schemaId);
    if (channel.schemaId !== 0 && schema == undefined) {
      problems.push(`topic ${channel.topic}: missing schema ${channel.schemaId} (dropped)`);
      continue;
    }
    let parsed;
    try {
      parsed = parseChannel({ messageEncoding: channel.messageEncoding, schema });
    } catch (error) {
      problems.push(`Error in topic ${channel.topic} (channel ${channel.id}): ${error.message} (dropped)`);
      continue;
    }
    const jsonSchema =
      schema != undefined && schema.data.length > 0
        ? JSON.parse(new TextDecoder().decode(schema.data))
        : undefined;
    if (schema?.name.startsWith("foxglove.")) {
      const published = foxgloveSchemas[schema.name.slice("foxglove.".length)];
      if (published == undefined) {
        problems.push(`topic ${channel.topic}: @foxglove/schemas has no ${schema.name}`);
      } else if (!deepEqual(jsonSchema, published)) {
        problems.push(`topic ${channel.topic}: ${schema.name} differs from @foxglove/schemas'`);
      }
    }
    channels.set(channel.id, { channel, schema, parsed, jsonSchema, count: 0, problems: 0 });
  }

  const byTopic = new Map([...channels.values()].map((c) => [c.channel.topic, c]));
  const wanted = [];
  for (const p of paths) {
    const parsedPath = parsePath(p);
    if (parsedPath == undefined) {
      problems.push(`plot path ${p}: not of the form /topic.field[index]...`);
      continue;
    }
    const c = byTopic.get(parsedPath.topic);
    if (c == undefined) {
      problems.push(`plot path ${p}: no topic ${parsedPath.topic} loaded`);
      continue;
    }
    const r = resolveType(c.parsed.datatypes, c.schema.name, parsedPath.steps);
    if (r.error != undefined) {
      problems.push(`plot path ${p}: ${r.error}`);
      continue;
    }
    wanted.push({ p, c, steps: parsedPath.steps, numbers: 0 });
  }

  const MAX_PER_TOPIC = 5;
  for await (const m of reader.readMessages({ validateCrcs: true })) {
    const c = channels.get(m.channelId);
    if (c == undefined) continue; // a dropped topic, already reported
    c.count += 1;
    const at = `${c.channel.topic} #${c.count}`;
    let value;
    try {
      value = c.parsed.deserialize(m.data);
    } catch (error) {
      problems.push(`${at}: does not parse: ${error.message}`);
      c.problems += 1;
      continue;
    }
    const found = [];
    checkValue(c.parsed.datatypes, c.schema.name, value, at, found);
    checkRequired(c.jsonSchema, value, at, found);
    if (found.length > 0) {
      c.problems += 1;
      if (c.problems <= MAX_PER_TOPIC) problems.push(...found.slice(0, 3));
    }
    for (const w of wanted) {
      if (w.c === c && typeof valueAt(value, w.steps) === "number") w.numbers += 1;
    }
  }
  await handle.close();

  for (const c of channels.values()) {
    if (c.problems > MAX_PER_TOPIC) {
      problems.push(`${c.channel.topic}: ${c.problems} messages with problems in all`);
    }
    console.log(
      `${c.channel.topic}: loaded (${c.schema?.name ?? "no schema"}, ${c.count} messages, ${c.problems} with problems)`,
    );
  }
  for (const w of wanted) {
    if (w.numbers === 0) {
      problems.push(`plot path ${w.p}: no message has a number there`);
    } else {
      console.log(`plot path ${w.p}: a number in ${w.numbers} messages`);
    }
  }
  const total = [...channels.values()].reduce((n, c) => n + c.count, 0);
  if (problems.length > 0) {
    for (const p of problems) console.error(`PROBLEM ${p}`);
    console.error(`${path.basename(file)}: ${problems.length} problems`);
    process.exit(1);
  }
  console.log(`viewer: ${channels.size} topics loaded, ${total} messages read, ${wanted.length} plot paths resolved`);
}

// live-client.js checks the live view's messages with the same code.
module.exports = { checkValue, checkRequired, parseChannel, foxgloveSchemas };

if (require.main === module) {
  main().catch((error) => {
    console.error(`PROBLEM ${error.stack ?? error}`);
    process.exit(1);
  });
}
