<?xml version="1.0" encoding="utf-8"?>
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <environment>
    <airspace remoteId="true"/>
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>0</x><y>10</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale><rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>a</name><prefabName>basicDrone</prefabName>
    <cmdList><string>wait 5</string></cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>15</x><y>10</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale><rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>b</name><prefabName>basicDrone</prefabName>
    <cmdList><string>wait 5</string></cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>300</x><y>10</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale><rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>c</name><prefabName>basicDrone</prefabName>
    <cmdList><string>wait 5</string></cmdList>
  </objectState>
</ArrayOfObjectState>
