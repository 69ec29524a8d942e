<?xml version="1.0"?>
<!-- Makes package://bestview_drake/... URLs resolve to this folder (Drake's PackageMap:
     parser.package_map().AddPackageXml("models/package.xml")). -->
<package format="3">
  <name>bestview_drake</name>
  <version>0.1.0</version>
  <description>Models of the bestview_drake station: RealSense D415/D435 cameras and the Panda flange bracket.</description>
  <maintainer email="bestview@example.com">bestview_drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
