<?xml version="1.0"?>
<experiment name="bad">
  <dataset generator="supernova" size="24" seed="1"/>
  <transfer_function preset="isosurfaces" centres="0.5 0.8" half_width="0.06" opacity="0.15"/>
  <image width="32" height="24"/>
  <render step="0.5" brick_size="8"/>
  <cluster platform="../../../platforms/paper-cluster-32.xml" nodes="2"/>
  <compositing compression="none"/>
  <occlusion enabled="off" threshold="100"/>
  <sweep>
    <param name="cluster@nodes" values="2 4 33"/>
  </sweep>
</experiment>
