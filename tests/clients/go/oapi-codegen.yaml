# oapi-codegen v2.9.0: models and a client with typed responses, in package ./trifocal.
package: trifocal
generate:
  models: true
  client: true
output: trifocal/trifocal.gen.go
