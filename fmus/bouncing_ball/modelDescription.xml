<?xml version="1.0" encoding="UTF-8"?>
<!-- A bouncing ball: h' = v, v' = -g, v = -e v at h = 0 (Model Exchange only, FMI 2.0; the C model in bouncing_ball.c).
     "@GUID@" is set by cosim fmu build. -->
<fmiModelDescription fmiVersion="2.0" modelName="bouncing_ball" guid="@GUID@"
  description="A bouncing ball: h' = v, v' = -g, v = -e v at h = 0"
  generationTool="cosim fmu build" variableNamingConvention="structured" numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="bouncing_ball" canGetAndSetFMUstate="true"
    canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="fmu_instance.c"/>
      <File name="fmi2_api.c"/>
      <File name="bouncing_ball.c"/>
    </SourceFiles>
  </ModelExchange>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="3"/>
  <ModelVariables>
    <!-- 1 --> <ScalarVariable name="h" valueReference="1" causality="output" variability="continuous" initial="exact" description="height"><Real start="1" unit="m"/></ScalarVariable>
    <!-- 2 --> <ScalarVariable name="der(h)" valueReference="2" causality="local" variability="continuous" initial="calculated"><Real derivative="1" unit="m/s"/></ScalarVariable>
    <!-- 3 --> <ScalarVariable name="v" valueReference="3" causality="output" variability="continuous" initial="exact" description="velocity"><Real start="0" unit="m/s"/></ScalarVariable>
    <!-- 4 --> <ScalarVariable name="der(v)" valueReference="4" causality="local" variability="continuous" initial="calculated"><Real derivative="3" unit="m/s2"/></ScalarVariable>
    <!-- 5 --> <ScalarVariable name="g" valueReference="5" causality="parameter" variability="fixed" description="gravity"><Real start="9.81" unit="m/s2"/></ScalarVariable>
    <!-- 6 --> <ScalarVariable name="e" valueReference="6" causality="parameter" variability="fixed" description="coefficient of restitution"><Real start="0.7"/></ScalarVariable>
    <!-- 7 --> <ScalarVariable name="v_min" valueReference="7" causality="parameter" variability="fixed" description="slowest bounce"><Real start="0.1" unit="m/s"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="3" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies=""/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies="5"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
