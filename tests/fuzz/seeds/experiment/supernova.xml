<?xml version="1.0"?>
<!-- The procedural supernova stand-in at 256^3 with four transparent isosurfaces at 15 %. -->
<scene name="supernova-256">
  <dataset generator="supernova" size="256" seed="1"/>
  <transfer_function preset="isosurfaces" centres="0.5 0.8 1.1 1.4" half_width="0.06"
                     opacity="0.15" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="30" elevation="20"/>
  <image width="1024" height="768"/>
  <render step="0.5" brick_size="32" threads="2"/>
</scene>
