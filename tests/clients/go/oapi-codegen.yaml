# oapi-codegen v2.9.0: models and a client with typed responses, in package ./trifocal.
package: trifocal
generate:
  models: true
  client: true
output-options:
  # Three response schemas (TrifocalFromCamerasResponse, FundamentalFromCamerasResponse,
  # EpipolarTransferResponse) have the name oapi-codegen gives the client's response wrapper of
  # their operation; without this option the package does not compile. With it, the wrappers of
  # those three operations are named ...Response2.
  resolve-type-name-collisions: true
output: trifocal/trifocal.gen.go
