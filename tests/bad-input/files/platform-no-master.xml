<?xml version='1.0'?>
<!DOCTYPE platform SYSTEM "https://simgrid.org/simgrid.dtd">
<platform version="4.1">
  <zone id="z" routing="Full">
    <host id="node-0" speed="1Gf" core="2"/>
    <host id="node-1" speed="1Gf" core="2"/>
    <link id="l" bandwidth="125MBps" latency="25us"/>
    <route src="node-0" dst="node-1"><link_ctn id="l"/></route>
  </zone>
</platform>
