<?xml version="1.0"?>
<package format="2">
  <name>orion_drake_models</name>
  <version>0.1.0</version>
  <description>
    Models for orion_drake: a Franka Emika Panda arm with the Franka hand
    (written from Franka's published kinematics), a table, and task objects.
    Everything is self-contained: no mesh downloads, no package://drake_models.
  </description>
  <maintainer email="orion-drake@example.org">orion_drake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
