<?xml version="1.0" encoding="UTF-8"?>
<!-- Builds the client that openapi-generator writes into ./client, then the demo that uses it:
     one reactor, so the generated jar never has to be installed in ~/.m2. -->
<project xmlns="http://maven.apache.org/POM/4.0.0"
         xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
         xsi:schemaLocation="http://maven.apache.org/POM/4.0.0 https://maven.apache.org/xsd/maven-4.0.0.xsd">
  <modelVersion>4.0.0</modelVersion>
  <groupId>dev.trifocal</groupId>
  <artifactId>trifocal-clients-java</artifactId>
  <version>1.0.0</version>
  <packaging>pom</packaging>
  <modules>
    <module>client</module>
    <module>demo</module>
  </modules>
  <build>
    <pluginManagement>
      <plugins>
        <plugin>
          <!-- the version `mvn -N dependency:copy` (the generator's jar) runs -->
          <artifactId>maven-dependency-plugin</artifactId>
          <version>3.3.0</version>
        </plugin>
      </plugins>
    </pluginManagement>
  </build>
</project>
