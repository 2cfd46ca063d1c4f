<?xml version="1.0" encoding="UTF-8"?>
<!-- A bouncing ball: h' = v, v' = -g, v = -e v at h = 0 (Model Exchange only, FMI 3.0: the same C model and value references as
     modelDescription.xml; 0 is time). "@GUID@" is set by cosim fmu build. -->
<fmiModelDescription fmiVersion="3.0" modelName="bouncing_ball" instantiationToken="@GUID@"
  description="A bouncing ball: h' = v, v' = -g, v = -e v at h = 0"
  generationTool="cosim fmu build" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="bouncing_ball" canGetAndSetFMUState="true" canSerializeFMUState="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="3"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="simulation time"/>
    <Float64 name="h" valueReference="1" causality="output" variability="continuous" initial="exact" start="1" unit="m" description="height"/>
    <Float64 name="der(h)" valueReference="2" causality="local" variability="continuous" initial="calculated" derivative="1" unit="m/s"/>
    <Float64 name="v" valueReference="3" causality="output" variability="continuous" initial="exact" start="0" unit="m/s" description="velocity"/>
    <Float64 name="der(v)" valueReference="4" causality="local" variability="continuous" initial="calculated" derivative="3" unit="m/s2"/>
    <Float64 name="g" valueReference="5" causality="parameter" variability="fixed" start="9.81" unit="m/s2" description="gravity"/>
    <Float64 name="e" valueReference="6" causality="parameter" variability="fixed" start="0.7" description="coefficient of restitution"/>
    <Float64 name="v_min" valueReference="7" causality="parameter" variability="fixed" start="0.1" unit="m/s" description="slowest bounce"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
    <Output valueReference="3"/>
    <ContinuousStateDerivative valueReference="2"/>
    <ContinuousStateDerivative valueReference="4"/>
    <InitialUnknown valueReference="2"/>
    <InitialUnknown valueReference="4"/>
    <EventIndicator valueReference="1"/>
  </ModelStructure>
</fmiModelDescription>
