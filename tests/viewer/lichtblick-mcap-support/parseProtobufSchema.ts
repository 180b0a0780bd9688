// Not Lichtblick's file: a stand-in for packages/mcap-support/src/parseProtobufSchema.ts, which
// parseChannel.ts imports. A run's record has JSON channels only, so the protobuf branch is never
// taken; leaving it out spares protobufjs. See README.md beside this file.
import { MessageDefinitionMap } from "./types";

export function parseProtobufSchema(
  schemaName: string,
  _schemaData: Uint8Array,
): { datatypes: MessageDefinitionMap; deserialize: (buffer: ArrayBufferView) => unknown } {
  throw new Error(`protobuf schema ${schemaName}: not vendored in tests/viewer`);
}
