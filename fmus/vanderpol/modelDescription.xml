<?xml version="1.0" encoding="UTF-8"?>
<!-- Van der Pol oscillator x0' = x1, x1' = mu (1 - x0^2) x1 - x0 (Model Exchange only, FMI 2.0; the C model in vanderpol.c).
     "@GUID@" is set by cosim fmu build. -->
<fmiModelDescription fmiVersion="2.0" modelName="vanderpol" guid="@GUID@"
  description="Van der Pol oscillator x0' = x1, x1' = mu (1 - x0^2) x1 - x0"
  generationTool="cosim fmu build" variableNamingConvention="structured" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="vanderpol" canGetAndSetFMUstate="true"
    canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="fmu_instance.c"/>
      <File name="fmi2_api.c"/>
      <File name="vanderpol.c"/>
    </SourceFiles>
  </ModelExchange>
  <DefaultExperiment startTime="0" stopTime="20"/>
  <ModelVariables>
    <!-- 1 --> <ScalarVariable name="x0" valueReference="1" causality="output" variability="continuous" initial="exact" description="position"><Real start="2"/></ScalarVariable>
    <!-- 2 --> <ScalarVariable name="der(x0)" valueReference="2" causality="local" variability="continuous" initial="calculated"><Real derivative="1"/></ScalarVariable>
    <!-- 3 --> <ScalarVariable name="x1" valueReference="3" causality="output" variability="continuous" initial="exact" description="velocity"><Real start="0"/></ScalarVariable>
    <!-- 4 --> <ScalarVariable name="der(x1)" valueReference="4" causality="local" variability="continuous" initial="calculated"><Real derivative="3"/></ScalarVariable>
    <!-- 5 --> <ScalarVariable name="mu" valueReference="5" causality="parameter" variability="fixed" description="damping"><Real start="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="3" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies="1 3"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies="1 3 5"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
