# make_mesh_jar.py OUT.ply AROUND PROFILE: a photogrammetry-like export for docs/performance.md (meshes):
# a decorated jar (outside, rim, inside down to 20 mm) as one triangle mesh, binary PLY, float xyz + uchar rgb, uint faces.
import math, sys, random
from array import array
out, A, P = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
H, T = 160.0, 5.0
def R(z): return 45.0 + 10.0 * math.sin(math.pi * z / H)
# profile: up the outside (0.8 of P), over the rim, down the inside to 20 mm
prof = []
no = int(P * 0.55); ni = P - no - 4
for k in range(no): prof.append((R(H * k / (no - 1)), H * k / (no - 1), 1))
for k in range(1, 4): prof.append((R(H) - T * k / 4, H, 0))
for k in range(ni): z = H - (H - 20.0) * k / (ni - 1); prof.append((R(z) - T, z, -1))
rng = random.Random(1)
xyz = array('f'); rgb = array('B')
for (r0, z, side) in prof:
    band = 0.45 if (abs(z - 110) < 4 or abs(z - 60) < 3) else 0.0
    for b in range(A):
        th = 2 * math.pi * b / A
        rel = 0.0
        if side == 1:
            rel = band + 0.3 * max(0.0, math.cos(12 * th) ** 8) * (1 if 80 < z < 100 else 0) + rng.gauss(0, 0.02)
        r = r0 + rel
        xyz.extend((r * math.cos(th), r * math.sin(th), z))
        g = 150 if band else 110
        rgb.extend((180, g, 90))
nv = len(prof) * A
faces = array('I')
for a in range(len(prof) - 1):
    for b in range(A):
        p = a * A + b; q = a * A + (b + 1) % A
        faces.extend((p, q, p + A, q, q + A, p + A))
nt = len(faces) // 3
with open(out, 'wb') as f:
    f.write(("ply\nformat binary_little_endian 1.0\ncomment synthetic photogrammetry-like jar\nelement vertex %d\n"
             "property float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\n"
             "property uchar blue\nelement face %d\nproperty list uchar uint vertex_indices\nend_header\n" % (nv, nt)).encode())
    buf = bytearray()
    import struct
    xb = xyz.tobytes(); cb = rgb.tobytes()
    vb = bytearray(15 * nv)
    for i in range(nv):
        vb[15*i:15*i+12] = xb[12*i:12*i+12]; vb[15*i+12:15*i+15] = cb[3*i:3*i+3]
    f.write(vb)
    fb = faces.tobytes(); tb = bytearray(13 * nt)
    for i in range(nt):
        tb[13*i] = 3; tb[13*i+1:13*i+13] = fb[12*i:12*i+12]
    f.write(tb)
print(nv, "vertices", nt, "triangles")
