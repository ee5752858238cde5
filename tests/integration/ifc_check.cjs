// Opens an IFC file with web-ifc and prints entity counts and the void/fill relations as JSON.
//   NODE_PATH=tools/node_modules node tests/integration/ifc_check.cjs FILE.ifc
const fs = require('fs');
const W = require('web-ifc');
(async () => {
  const api = new W.IfcAPI();
  await api.Init();
  const id = api.OpenModel(new Uint8Array(fs.readFileSync(process.argv[2])));
  const count = (t) => api.GetLineIDsWithType(id, t).size();
  const out = {
    schema: api.GetModelSchema(id),
    IfcProject: count(W.IFCPROJECT), IfcSite: count(W.IFCSITE), IfcBuilding: count(W.IFCBUILDING),
    IfcBuildingStorey: count(W.IFCBUILDINGSTOREY), IfcSpace: count(W.IFCSPACE), IfcWall: count(W.IFCWALL),
    IfcSlab: count(W.IFCSLAB), IfcCovering: count(W.IFCCOVERING), IfcOpeningElement: count(W.IFCOPENINGELEMENT),
    IfcWindow: count(W.IFCWINDOW), IfcDoor: count(W.IFCDOOR), IfcRelVoidsElement: count(W.IFCRELVOIDSELEMENT),
    IfcRelFillsElement: count(W.IFCRELFILLSELEMENT), IfcRelSpaceBoundary: count(W.IFCRELSPACEBOUNDARY),
    voids: [], fills: [], geometry: 0,
  };
  const voids = api.GetLineIDsWithType(id, W.IFCRELVOIDSELEMENT);
  for (let i = 0; i < voids.size(); ++i) {
    const r = api.GetLine(id, voids.get(i));
    const wall = api.GetLine(id, r.RelatingBuildingElement.value), op = api.GetLine(id, r.RelatedOpeningElement.value);
    out.voids.push([wall.Name.value, op.Name.value, wall.Tag ? wall.Tag.value : '']);
  }
  const fills = api.GetLineIDsWithType(id, W.IFCRELFILLSELEMENT);
  for (let i = 0; i < fills.size(); ++i) {
    const r = api.GetLine(id, fills.get(i));
    const op = api.GetLine(id, r.RelatingOpeningElement.value), el = api.GetLine(id, r.RelatedBuildingElement.value);
    out.fills.push([op.Name.value, el.Name.value, el.OverallWidth.value, el.OverallHeight.value]);
  }
  // Meshes web-ifc can build from the bodies (the extrusions are readable geometry).
  api.StreamAllMeshes(id, (m) => { out.geometry += 1; });
  api.CloseModel(id);
  console.log(JSON.stringify(out));
})().catch((e) => { console.error(String(e)); process.exit(2); });
