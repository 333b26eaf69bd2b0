<?xml version="1.0" encoding="utf-8"?>
<!-- Airspace declared in a scenario (docs/scenarios.md, Airspace): a no-fly zone around a hospital, active
     from 60 s to 600 s, a restricted stadium, two altitude layers by heading and a one-way corridor.
     utsim check warns that drone 1's first leg crosses the hospital. -->
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <environment>
    <area><min><x>-500</x><y>0</y><z>-500</z></min><max><x>500</x><y>150</y><z>500</z></max></area>
    <airspace>
      <zone name="hospital" kind="no-fly" floor="0" ceiling="120" from="60" until="600">
        <point x="-50" z="-50"/><point x="50" z="-50"/><point x="50" z="50"/><point x="-50" z="50"/>
      </zone>
      <zone name="stadium" kind="restricted" floor="0" ceiling="80"><circle x="300" z="300" radius="40"/></zone>
      <layer floor="30" ceiling="40" fromHeading="0" toHeading="180"/>
      <layer floor="40" ceiling="50" fromHeading="180" toHeading="360"/>
      <corridor name="east" width="20" floor="50" ceiling="60" direction="forward">
        <point x="-400" z="100"/><point x="400" z="100"/>
      </corridor>
    </airspace>
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>-200</x><y>50</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale>
    <rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>drone 1</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>setSpeed 5</string>
      <string>move x200 y50 z0</string>
      <string>move x200 y50 z300</string>
    </cmdList>
  </objectState>
</ArrayOfObjectState>
