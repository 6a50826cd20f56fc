nodes = 8
this is not XML
