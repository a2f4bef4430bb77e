<?xml version="1.0"?>
<!-- Default initial conditions (fdm.py overrides position/altitude from FdmConfig). -->
<initialize name="ground">
  <latitude unit="DEG">52.5134</latitude>
  <longitude unit="DEG">13.3266</longitude>
  <elevation unit="M">50.0</elevation>
  <altitude unit="M">50.0633</altitude>
  <psi unit="DEG">0.0</psi>
  <ubody unit="M/S">0.0</ubody>
  <vbody unit="M/S">0.0</vbody>
  <wbody unit="M/S">0.0</wbody>
</initialize>
