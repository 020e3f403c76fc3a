"""A ``pipeline.Scene`` as VTK objects, exactly as the reference draws it (see the package's
docstring): world-space geometry computed in float64, the scene's lights as VTK scene lights,
the material through the raw ``vtkProperty`` setters, the per-vertex Gouraud light loop as
shader replacements, the camera set field by field."""
from __future__ import annotations

import numpy as np

from pipeline.scene import DirectionalLight, PointLight


def _world_geometry(mesh):
    """World-space geometry of one mesh, computed in float64 before VTK sees it (VTK would do the
    model transform in float32). Returns points (V, 3), unit vertex normals (V, 3) and unit face
    normals (F, 3) (counter-clockwise winding = front; 0 for a degenerate face), all float64."""
    m = np.asarray(mesh.transform, dtype=np.float64)
    pts = mesh.vertices @ m[:3, :3].T + m[:3, 3]
    normal_matrix = np.linalg.inv(m[:3, :3]).T  # inverse-transpose keeps normals perpendicular
    vn = _normalize(mesh.vertex_normals @ normal_matrix.T)
    f = mesh.faces
    fn = _normalize(np.cross(pts[f[:, 1]] - pts[f[:, 0]], pts[f[:, 2]] - pts[f[:, 0]]))
    return pts, vn, fn


def _normalize(v):
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def polydata(points, faces, point_normals=None, cell_normals=None):
    """A ``vtkPolyData`` of triangles: ``points`` (V, 3) float, ``faces`` (F, 3) int, optional
    ``point_normals`` (V, 3) or ``cell_normals`` (F, 3) — how the reference hands a mesh to VTK."""
    import vtk
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray

    poly = vtk.vtkPolyData()
    vpts = vtk.vtkPoints()
    vpts.SetData(numpy_to_vtk(np.ascontiguousarray(points, dtype=np.float64), deep=True))
    poly.SetPoints(vpts)
    conn = np.ascontiguousarray(faces, dtype=np.int64).reshape(-1)
    offsets = np.arange(0, len(conn) + 1, 3, dtype=np.int64)
    cells = vtk.vtkCellArray()
    cells.SetData(numpy_to_vtkIdTypeArray(offsets, deep=True),
                  numpy_to_vtkIdTypeArray(conn, deep=True))
    poly.SetPolys(cells)
    if point_normals is not None:
        arr = numpy_to_vtk(np.ascontiguousarray(point_normals, dtype=np.float64), deep=True)
        arr.SetName("Normals")
        poly.GetPointData().SetNormals(arr)
    if cell_normals is not None:
        arr = numpy_to_vtk(np.ascontiguousarray(cell_normals, dtype=np.float64), deep=True)
        arr.SetName("Normals")
        poly.GetCellData().SetNormals(arr)
    return poly


def vtk_light(light):
    """A ``vtkLight`` (scene light) of a ``DirectionalLight`` or ``PointLight``."""
    import vtk

    lt = vtk.vtkLight()
    # Scene light: world-space position/focal point (a headlight would take VTK's special
    # infinite-viewer branch, see reference-facts.md).
    lt.SetLightTypeToSceneLight()
    lt.SetSwitch(True)
    if isinstance(light, DirectionalLight):
        d = np.asarray(light.direction)
        lt.SetPositional(False)
        lt.SetFocalPoint(0.0, 0.0, 0.0)
        lt.SetPosition(*(-d))  # VTK's light travels position -> focal point
        lt.SetAttenuationValues(1.0, 0.0, 0.0)
    elif isinstance(light, PointLight):
        p = np.asarray(light.position)
        lt.SetPositional(True)
        lt.SetPosition(*p)
        lt.SetFocalPoint(*(p - np.array([0.0, 0.0, 1.0])))  # only a spotlight's axis uses it
        lt.SetConeAngle(90.0)  # >= 90: not a spotlight (the default 30 is a hard-edged spot)
        lt.SetAttenuationValues(*light.attenuation)
    else:
        raise ValueError(f"unsupported light type {type(light).__name__}")
    lt.SetColor(*light.color)  # VTK's lightColor = intensity * diffuse colour
    lt.SetIntensity(float(light.intensity))
    return lt


def _set_material(prop, material, ambient, lit: bool):
    if lit:
        prop.LightingOn()
        prop.SetAmbient(material.ka)
        prop.SetDiffuse(material.kd)
        prop.SetSpecular(material.ks)
        prop.SetSpecularPower(material.n)
        # VTK draws ka * Ca and ignores the renderer ambient; Ca = I_a * C_d gives ka I_a C_d.
        prop.SetAmbientColor(*(np.asarray(ambient) * np.asarray(material.color)))
        prop.SetDiffuseColor(*material.color)
        prop.SetSpecularColor(*material.specular_color)
    else:
        # Lighting off: VTK writes ambient*Ca + diffuse*Cd; choose exactly C_d.
        prop.LightingOff()
        prop.SetAmbient(1.0)
        prop.SetAmbientColor(*material.color)
        prop.SetDiffuse(0.0)
        prop.SetDiffuseColor(*material.color)
        prop.SetSpecular(0.0)
    prop.SetOpacity(1.0)


def gouraud_shaders(lights):
    """GLSL for the per-vertex light loop: (vertex Light::Dec, vertex Light::Impl, fragment
    Light::Dec, fragment Light::Impl). The loop is VTK's own per-fragment code (vtkOpenGLPoly-
    DataMapper, OpenGL2, non-PBR), unrolled over ``lights`` with each light's type known. The
    uniform names are VTK's: VTK sets them for the program, in whichever stage they are used."""
    dec = [
        "//VTK::Light::Dec",
        "uniform float ambientIntensity;", "uniform float diffuseIntensity;",
        "uniform float opacityUniform;", "uniform vec3 ambientColorUniform;",
        "uniform vec3 diffuseColorUniform;", "uniform float specularIntensity;",
        "uniform vec3 specularColorUniform;", "uniform float specularPowerUniform;",
    ]
    body = []
    for i, light in enumerate(lights):
        dec.append(f"uniform vec3 lightColor{i};")
        dec.append(f"uniform vec3 lightDirectionVC{i};")
        if isinstance(light, PointLight):
            dec.append(f"uniform vec3 lightPositionVC{i};")
            dec.append(f"uniform vec3 lightAttenuation{i};")
            body.append(f"""
  L = P - lightPositionVC{i};
  dist = length(L);
  L = normalize(L);
  att = 1.0 / (lightAttenuation{i}.x + lightAttenuation{i}.y * dist
               + lightAttenuation{i}.z * dist * dist);""")
        else:
            body.append(f"""
  L = lightDirectionVC{i};
  att = 1.0;""")
        body.append(f"""
  df = max(0.0, att * dot(n, -L));
  diffuse += df * lightColor{i};
  sf = sign(df) * att * pow(max(1e-5, dot(reflect(L, n), V)), specularPowerUniform);
  specular += sf * lightColor{i};""")
    dec.append("smooth out vec4 gouraudFrontVSOutput;")
    dec.append("smooth out vec4 gouraudBackVSOutput;")
    dec.append(f"""
vec3 gouraudShade(vec3 n, vec3 P)
{{
  vec3 V = normalize(-P);  // local viewer: the eye is the origin of view coordinates
  vec3 diffuse = vec3(0.0);
  vec3 specular = vec3(0.0);
  vec3 L;
  float dist, att, df, sf;
  {''.join(body)}
  return ambientIntensity * ambientColorUniform
       + diffuse * (diffuseIntensity * diffuseColorUniform)
       + specular * (specularIntensity * specularColorUniform);
}}""")
    vs_impl = """//VTK::Light::Impl
  {
    vec3 nG = normalize(normalMatrix * normalMC);
    gouraudFrontVSOutput = vec4(gouraudShade(nG, vertexVCVSOutput.xyz), opacityUniform);
    gouraudBackVSOutput = vec4(gouraudShade(-nG, vertexVCVSOutput.xyz), opacityUniform);
  }"""
    # Fragment: keep VTK's declarations, drop its lighting; `smooth` (perspective-correct) is
    # GLSL's default interpolation qualifier.
    fs_dec = "//VTK::Light::Dec\nsmooth in vec4 gouraudFrontVSOutput;\nsmooth in vec4 gouraudBackVSOutput;"
    fs_impl = "fragOutput0 = gl_FrontFacing ? gouraudFrontVSOutput : gouraudBackVSOutput;"
    return "\n".join(dec), vs_impl, fs_dec, fs_impl


def mesh_actor(mesh, mode, ambient, lights, cull_backfaces):
    """(vtkActor, vtkPolyDataMapper) of one mesh in ``mode`` (its normals, material, shading
    and, in gouraud mode, the per-vertex light loop of ``lights``)."""
    import vtk

    pts, vn, fn = _world_geometry(mesh)
    if mode == "flat":
        poly = polydata(pts, mesh.faces, cell_normals=fn)
    elif mode in ("phong", "gouraud"):
        poly = polydata(pts, mesh.faces, point_normals=vn)
    else:
        poly = polydata(pts, mesh.faces)
    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputData(poly)
    mapper.ScalarVisibilityOff()
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    prop = actor.GetProperty()
    _set_material(prop, mesh.material, ambient, lit=mode in ("flat", "gouraud", "phong"))
    if mode == "flat":
        prop.SetInterpolationToFlat()
    elif mode in ("phong", "gouraud"):
        prop.SetInterpolationToPhong()
    prop.SetBackfaceCulling(bool(cull_backfaces))
    if mode == "gouraud":
        vs_dec, vs_impl, fs_dec, fs_impl = gouraud_shaders(lights)
        sp = actor.GetShaderProperty()
        # first=True: our text replaces the tag before VTK fills it in; a kept tag lets VTK add
        # its own code after ours, a dropped tag (fragment Light::Impl) removes VTK's lighting.
        sp.AddVertexShaderReplacement("//VTK::Light::Dec", True, vs_dec, False)
        sp.AddVertexShaderReplacement("//VTK::Light::Impl", True, vs_impl, False)
        sp.AddFragmentShaderReplacement("//VTK::Light::Dec", True, fs_dec, False)
        sp.AddFragmentShaderReplacement("//VTK::Light::Impl", True, fs_impl, False)
    return actor, mapper


def set_camera(renderer, camera):
    """The renderer's camera set to ``camera`` field by field, the clipping range last."""
    cam = renderer.GetActiveCamera()
    cam.SetPosition(*camera.eye)
    cam.SetFocalPoint(*camera.target)
    cam.SetViewUp(*camera.up)
    if camera.projection == "orthographic":
        cam.ParallelProjectionOn()
        cam.SetParallelScale(camera.height / 2.0)  # VTK's parallel scale is half the height
    else:
        cam.ParallelProjectionOff()
        cam.SetViewAngle(camera.fov)  # vertical field of view, degrees
    cam.SetClippingRange(camera.near, camera.far)  # LAST: other setters may reset it
    return cam
