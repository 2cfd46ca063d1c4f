<?xml version="1.0" encoding="UTF-8"?>
<!-- Van der Pol oscillator x0' = x1, x1' = mu (1 - x0^2) x1 - x0 (Model Exchange only, FMI 3.0: the same C model and value references as
     modelDescription.xml; 0 is time). "@GUID@" is set by cosim fmu build. -->
<fmiModelDescription fmiVersion="3.0" modelName="vanderpol" instantiationToken="@GUID@"
  description="Van der Pol oscillator x0' = x1, x1' = mu (1 - x0^2) x1 - x0"
  generationTool="cosim fmu build" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="vanderpol" needsCompletedIntegratorStep="true" canGetAndSetFMUState="true" canSerializeFMUState="true"/>
  <DefaultExperiment startTime="0" stopTime="20"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="simulation time"/>
    <Float64 name="x0" valueReference="1" causality="output" variability="continuous" initial="exact" start="2" description="position"/>
    <Float64 name="der(x0)" valueReference="2" causality="local" variability="continuous" initial="calculated" derivative="1"/>
    <Float64 name="x1" valueReference="3" causality="output" variability="continuous" initial="exact" start="0" description="velocity"/>
    <Float64 name="der(x1)" valueReference="4" causality="local" variability="continuous" initial="calculated" derivative="3"/>
    <Float64 name="mu" valueReference="5" causality="parameter" variability="fixed" start="1" description="damping"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
    <Output valueReference="3"/>
    <ContinuousStateDerivative valueReference="2"/>
    <ContinuousStateDerivative valueReference="4"/>
    <InitialUnknown valueReference="2"/>
    <InitialUnknown valueReference="4"/>
  </ModelStructure>
</fmiModelDescription>
