<?xml version="1.0" encoding="UTF-8" standalone="no"?>
<Scenery>
  <Metric kind="KerrBL"> <Spin> 0. </Spin> </Metric>
  <Screen>
    <Position> 1000. 50.00000000000001 1.0471975511965976 0. </Position>
    <Time unit="geometrical_time"> 1000. </Time>
    <FieldOfView> 1.0471975511965976 </FieldOfView>
    <Resolution> 256 </Resolution>
    <AngleKind>Rectilinear</AngleKind>
    <ObserverKind>ZAMO</ObserverKind>
  </Screen>
  <Astrobj kind="ThinDisk">
    <InnerRadius> 6.0 </InnerRadius>
    <OuterRadius> 24.0 </OuterRadius>
  </Astrobj>
  <Quantities> Intensity Redshift </Quantities>
  <MinimumTime> 0. </MinimumTime>
</Scenery>
