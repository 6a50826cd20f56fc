<?xml version="1.0"?>
<scene>
  <dataset file="huge-gzip.nrrd"/>
  <transfer_function preset="isosurfaces" centres="0.5" half_width="0.1" opacity="0.2"/>
  <image width="16" height="12"/>
  <render step="0.5" brick_size="8"/>
</scene>
