# buf configuration: `npx buf lint` (from web/, where @bufbuild/buf is pinned) checks the wire contracts.
version: v2
modules:
  - path: .
lint:
  use:
    - STANDARD
breaking:
  use:
    - FILE
