<platform version="4.1">
  <zone id="z"
</platform>
