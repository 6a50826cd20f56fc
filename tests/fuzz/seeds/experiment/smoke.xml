<?xml version="1.0"?>
<!-- A tiny experiment for tests: a 48^3 procedural supernova, a 64x48 image, 1 to 3 nodes of
     the paper's cluster, without and with LZO compression (6 configurations, seconds in all). -->
<experiment name="smoke">
  <dataset generator="supernova" size="48" seed="1"/>
  <transfer_function preset="isosurfaces" centres="0.5 0.8 1.1 1.4" half_width="0.06"
                     opacity="0.15" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="30" elevation="20"/>
  <image width="64" height="48"/>
  <render step="0.5" brick_size="16"/>
  <cluster platform="platform.xml" cores_per_node="2"/>
  <sweep>
    <param name="cluster@nodes" values="1 2 3"/>
    <param name="compositing@compression" values="none lzo"/>
  </sweep>
</experiment>
