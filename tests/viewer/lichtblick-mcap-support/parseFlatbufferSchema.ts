// Not Lichtblick's file: a stand-in for packages/mcap-support/src/parseFlatbufferSchema.ts, which
// parseChannel.ts imports. A run's record has JSON channels only, so the flatbuffer branch is
// never taken; the real module needs flatbuffers_reflection 1.3.0, which the npm registry
// reachable here does not have. See README.md beside this file.
import { MessageDefinitionMap } from "./types";

export function parseFlatbufferSchema(
  schemaName: string,
  _schemaArray: Uint8Array,
): { datatypes: MessageDefinitionMap; deserialize: (buffer: ArrayBufferView) => unknown } {
  throw new Error(`flatbuffer schema ${schemaName}: not vendored in tests/viewer`);
}
