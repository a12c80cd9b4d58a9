<?xml version="1.0"?>
<package format="2">
  <name>scrapsort_models</name>
  <version>0.1.0</version>
  <description>Robot, tool and workspace models of the scrapsort station, written from published parameters.</description>
  <maintainer email="dev@scrapsort.invalid">scrapsort developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
