# openapi-generator-cli 7.27.0, generator `java`, library `native` (java.net.http, Java 11+).
generatorName: java
library: native
inputSpec: openapi.json
outputDir: client
groupId: dev.trifocal
artifactId: trifocal-client
artifactVersion: 1.0.0
invokerPackage: dev.trifocal.client
apiPackage: dev.trifocal.client.api
modelPackage: dev.trifocal.client.model
hideGenerationTimestamp: true
globalProperties:
  apiTests: "false"
  modelTests: "false"
  apiDocs: "false"
  modelDocs: "false"
