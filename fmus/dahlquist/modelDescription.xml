<?xml version="1.0" encoding="UTF-8"?>
<!-- Dahlquist's test equation x' = -k x (Co-Simulation and Model Exchange, FMI 2.0; the C model in dahlquist.c).
     "@GUID@" is set by cosim fmu build. -->
<fmiModelDescription fmiVersion="2.0" modelName="dahlquist" guid="@GUID@"
  description="Dahlquist's test equation x' = -k x"
  generationTool="cosim fmu build" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="dahlquist" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="fmu_instance.c"/>
      <File name="fmi2_api.c"/>
      <File name="dahlquist.c"/>
    </SourceFiles>
  </CoSimulation>
  <ModelExchange modelIdentifier="dahlquist" canGetAndSetFMUstate="true"
    canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="fmu_instance.c"/>
      <File name="fmi2_api.c"/>
      <File name="dahlquist.c"/>
    </SourceFiles>
  </ModelExchange>
  <DefaultExperiment startTime="0" stopTime="10"/>
  <ModelVariables>
    <!-- 1 --> <ScalarVariable name="x" valueReference="1" causality="output" variability="continuous" initial="exact" description="the state"><Real start="1"/></ScalarVariable>
    <!-- 2 --> <ScalarVariable name="der(x)" valueReference="2" causality="local" variability="continuous" initial="calculated"><Real derivative="1"/></ScalarVariable>
    <!-- 3 --> <ScalarVariable name="k" valueReference="3" causality="parameter" variability="fixed" description="rate"><Real start="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="1"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2" dependencies="1 3"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
