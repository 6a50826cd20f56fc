<?xml version="1.0"?>
<transfer_function>
  <point value="0.2" color="1 0.5" opacity="0"/>
</transfer_function>
