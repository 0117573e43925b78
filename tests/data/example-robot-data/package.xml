<?xml version="1.0"?>
<!-- ftlog's test data: the UR5's collision meshes, copied unchanged from the example-robot-data
     package 6.0.0 (robots/ur_description/meshes/ur5/collision/*.stl; BSD 2-Clause, see
     ../LICENSE.example-robot-data), laid out as that package so that the bundled URDFs'
     package://example-robot-data/... URIs resolve with --package-path tests/data -->
<package format="3">
  <name>example-robot-data</name>
  <version>6.0.0</version>
  <description>UR5 collision meshes for ftlog's tests</description>
  <maintainer email="none@example.com">ftlog</maintainer>
  <license>BSD-2-Clause</license>
</package>
