<?xml version="1.0" encoding="UTF-8"?>
<!-- A counter stepped by time events (Model Exchange only, FMI 3.0: the same C model and value references as
     modelDescription.xml; 0 is time). "@GUID@" is set by cosim fmu build. -->
<fmiModelDescription fmiVersion="3.0" modelName="stair" instantiationToken="@GUID@"
  description="A counter stepped by time events"
  generationTool="cosim fmu build" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="stair" canGetAndSetFMUState="true" canSerializeFMUState="true"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="10"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="simulation time"/>
    <Int32 name="counter" valueReference="1" causality="output" variability="discrete" initial="exact" start="1" description="the step count"/>
    <Float64 name="period" valueReference="2" causality="parameter" variability="fixed" start="1" unit="s" description="time between events"/>
    <Int32 name="stop" valueReference="3" causality="parameter" variability="fixed" start="0" description="terminate at this count (0: never)"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
  </ModelStructure>
</fmiModelDescription>
