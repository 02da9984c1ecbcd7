// An independent MCAP reader: the TypeScript @mcap/core (indexed and streaming readers),
// with fzstd for zstd chunks. Prints one JSON summary of the file to stdout:
//   node read_mcap.mjs FILE.mcap
// Exit status 1 (and a message on stderr) when the file cannot be read.
import { open, readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { decompress } from "fzstd";

const decompressHandlers = {
  zstd: (buffer, decompressedSize) => {
    const out = decompress(buffer);
    if (BigInt(out.byteLength) !== decompressedSize) {
      throw new Error(`zstd chunk: ${out.byteLength} bytes, header says ${decompressedSize}`);
    }
    return out;
  },
};

async function main(path) {
  const fh = await open(path, "r");
  const readable = {
    size: async () => BigInt((await fh.stat()).size),
    read: async (offset, size) => {
      const buf = new Uint8Array(Number(size));
      await fh.read(buf, 0, Number(size), Number(offset));
      return buf;
    },
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const decoder = new TextDecoder();
  const schemas = [...reader.schemasById.values()].map((s) => ({
    id: s.id,
    name: s.name,
    encoding: s.encoding,
    schema: s.encoding === "jsonschema" ? JSON.parse(decoder.decode(s.data)) : null,
  }));
  const channels = [...reader.channelsById.values()].map((c) => ({
    id: c.id,
    topic: c.topic,
    messageEncoding: c.messageEncoding,
    schemaName: reader.schemasById.get(c.schemaId)?.name ?? null,
  }));
  const topics = {};
  for await (const m of reader.readMessages({ validateCrcs: true })) {
    const ch = reader.channelsById.get(m.channelId);
    const body = JSON.parse(decoder.decode(m.data));
    const t = topics[ch.topic] ?? (topics[ch.topic] = { count: 0, logTimes: [], messages: [], timestampMismatch: 0 });
    t.count += 1;
    t.logTimes.push(m.logTime.toString());
    t.messages.push(body);
    if (m.publishTime !== m.logTime) t.timestampMismatch += 1;
    if (body.timestamp) {
      const ns = BigInt(body.timestamp.sec) * 1000000000n + BigInt(body.timestamp.nsec);
      if (ns !== m.logTime) t.timestampMismatch += 1;
    }
  }
  const metadata = [];
  for await (const md of reader.readMetadata()) {
    metadata.push({ name: md.name, metadata: Object.fromEntries(md.metadata) });
  }
  const attachments = [];
  for await (const a of reader.readAttachments({ validateCrcs: true })) {
    attachments.push({ name: a.name, mediaType: a.mediaType, size: a.data.byteLength, text: decoder.decode(a.data) });
  }
  await fh.close();

  // The streaming reader walks every record from the start, validating the CRCs again.
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  stream.append(await readFile(path));
  const records = {};
  for (let r; (r = stream.nextRecord()); ) records[r.type] = (records[r.type] ?? 0) + 1;
  if (!stream.done()) throw new Error("the streaming reader did not reach the end of the file");

  const st = reader.statistics;
  const out = {
    library: reader.header.library,
    profile: reader.header.profile,
    schemas,
    channels,
    chunkCompression: [...new Set(reader.chunkIndexes.map((c) => c.compression))],
    chunkCount: reader.chunkIndexes.length,
    statistics: st
      ? { messageCount: st.messageCount.toString(), start: st.messageStartTime.toString(), end: st.messageEndTime.toString() }
      : null,
    metadata,
    attachments,
    topics,
    records,
  };
  process.stdout.write(JSON.stringify(out));
}

main(process.argv[2]).catch((err) => {
  process.stderr.write(`read_mcap.mjs: ${process.argv[2]}: ${err?.message ?? err}\n`);
  process.exit(1);
});
