# TypeScript from the wire contract (../proto): `npm run proto` regenerates src/gen (committed);
# `npm run proto:check` fails when src/gen is stale. The plugin is the pinned local protoc-gen-es.
version: v2
inputs:
  - directory: ../proto
plugins:
  - local: node_modules/.bin/protoc-gen-es
    out: src/gen
    opt: target=ts
clean: true
