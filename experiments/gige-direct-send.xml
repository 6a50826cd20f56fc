<?xml version="1.0"?>
<!-- The network's share of a frame, with a render that costs next to nothing (experiments/
     gige_check.py): every node's bounding rectangle covers the whole 1024x768 screen, so the
     direct send moves full frames, float32 (16 B a pixel) or 8-bit (4 B).

     How: a 16x32x16 procedural volume in 8-voxel bricks (2x4x2 bricks) is cut by the KD-tree
     across y, the axis with the most bricks, so 2 to 4 nodes get slabs one behind the other
     along the view (the orbit's eye is on +y). The orthographic view is 8 mm high and 10.7 mm
     wide, inside the volume's 15 x 15 mm face, so each slab covers every pixel. The transfer
     function is one low opacity everywhere: no brick is culled, no ray terminates (at most
     1 - 0.98^32 = 48 % over the whole depth), every pixel is sent. Step 4 voxels (ghost 4),
     nearest, no shading: 8 samples a ray in all. The node count is the number of MPI ranks
     (cluster@nodes); for the simulation the platform is the one `sortlast calibrate-network`
     measured on the emulated cluster (cluster@platform), one node per machine. -->
<experiment name="gige-direct-send">
  <dataset generator="supernova" size="16 32 16" seed="1"/>
  <transfer_function unit_length="1">
    <point value="-1000" color="0.8 0.8 0.8" opacity="0.02"/>
    <point value="1000" color="0.8 0.8 0.8" opacity="0.02"/>
  </transfer_function>
  <camera projection="orthographic" height="8" azimuth="0" elevation="0"/>
  <image width="1024" height="768"/>
  <render step="4" step_unit="voxel" brick_size="8" ghost="4" interpolation="nearest"
          table_size="16"/>
  <shading enabled="off"/>
  <cluster platform="../platforms/this-machine.xml" nodes="2" cores_per_node="1"
           placement="one-per-host" network="exact"/>
  <compositing compression="none"/>
  <occlusion enabled="off"/>
  <sweep>
    <param name="compositing@transport" values="float32 rgba8"/>
  </sweep>
</experiment>
