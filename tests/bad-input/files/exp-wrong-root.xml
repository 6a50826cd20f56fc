<?xml version="1.0"?>
<scene>
  <dataset generator="supernova" size="24"/>
</scene>
