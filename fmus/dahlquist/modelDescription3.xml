<?xml version="1.0" encoding="UTF-8"?>
<!-- Dahlquist's test equation x' = -k x (Co-Simulation and Model Exchange, FMI 3.0: the same C model and value references as
     modelDescription.xml; 0 is time). "@GUID@" is set by cosim fmu build. -->
<fmiModelDescription fmiVersion="3.0" modelName="dahlquist" instantiationToken="@GUID@"
  description="Dahlquist's test equation x' = -k x"
  generationTool="cosim fmu build" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="dahlquist" canGetAndSetFMUState="true" canSerializeFMUState="true"/>
  <CoSimulation modelIdentifier="dahlquist" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true" canSerializeFMUState="true" hasEventMode="false"/>
  <DefaultExperiment startTime="0" stopTime="10"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="simulation time"/>
    <Float64 name="x" valueReference="1" causality="output" variability="continuous" initial="exact" start="1" description="the state"/>
    <Float64 name="der(x)" valueReference="2" causality="local" variability="continuous" initial="calculated" derivative="1"/>
    <Float64 name="k" valueReference="3" causality="parameter" variability="fixed" start="1" description="rate"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
    <ContinuousStateDerivative valueReference="2"/>
    <InitialUnknown valueReference="2"/>
  </ModelStructure>
</fmiModelDescription>
