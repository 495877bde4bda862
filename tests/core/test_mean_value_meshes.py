"""Small synthetic meshes for the mean-value tests and benchmark (Blender polygon layout, CCW from outside)."""
import numpy as np


def _pack(faces):
    faces = [list(map(int, f)) for f in faces]
    return (np.array([len(f) for f in faces], dtype=np.int32),
            np.array([v for f in faces for v in f], dtype=np.int32))


def grid(nx=6, ny=5, *, bump=0.2):
    """Open quad grid in the xy-plane with a smooth bump; normal +z."""
    x, y = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny), indexing="xy")
    z = bump * np.sin(np.pi * x) * np.sin(np.pi * y) + 0.05 * x * y
    V = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    faces = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            a = j * nx + i
            faces.append([a, a + 1, a + 1 + nx, a + nx])
    return V, *_pack(faces)


def quad_sphere(n=6, *, radii=(1.0, 0.8, 1.3), bumps=0.05, seed=0):
    """Subdivided cube of quads projected to an ellipsoid with bumps (closed, genus 0)."""
    index = {}
    verts = []
    faces = []

    def vid(p):
        key = tuple(np.round(p, 9))
        if key not in index:
            index[key] = len(verts)
            verts.append(p)
        return index[key]

    t = np.linspace(-1, 1, n + 1)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u_ax, v_ax = [a for a in range(3) if a != axis]
            for i in range(n):
                for j in range(n):
                    quad = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = np.zeros(3)
                        p[axis] = sign
                        p[u_ax] = t[i + di]
                        p[v_ax] = t[j + dj]
                        quad.append(vid(p))
                    # orient outward
                    P = [verts[q] for q in quad]
                    nrm = np.cross(P[1] - P[0], P[2] - P[0])
                    if nrm[axis] * sign < 0:
                        quad = quad[::-1]
                    faces.append(quad)
    V = np.array(verts)
    V /= np.linalg.norm(V, axis=1)[:, None]
    rng = np.random.default_rng(seed)
    k = rng.normal(size=(3, 3))
    V = V * (1.0 + bumps * np.sin(V @ k).sum(axis=1))[:, None]
    V *= np.array(radii)
    return V, *_pack(faces)


def icosphere(level=2, *, radii=(1.0, 1.1, 0.9)):
    """Triangle icosphere (closed), stretched to an ellipsoid."""
    p = (1 + 5 ** 0.5) / 2
    V = [[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p],
         [0, -1, -p], [0, 1, -p], [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]]
    F = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
         [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
         [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    V = [np.array(v, float) / np.linalg.norm(v) for v in V]
    for _ in range(level):
        mid = {}

        def m(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                q = V[a] + V[b]
                V.append(q / np.linalg.norm(q))
                mid[key] = len(V) - 1
            return mid[key]
        F = [f for a, b, c in F for f in ([a, m(a, b), m(c, a)], [b, m(b, c), m(a, b)],
                                          [c, m(c, a), m(b, c)], [m(a, b), m(b, c), m(c, a)])]
    return np.array(V) * np.array(radii), *_pack(F)


def cylinder(n_around=12, n_up=6, *, radius=0.5, height=2.0):
    """Open quad cylinder (two boundary loops), axis z, normals outward."""
    ang = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    zs = np.linspace(0, height, n_up)
    V = np.array([[radius * (1 + 0.1 * np.sin(3 * z)) * np.cos(a), radius * np.sin(a), z]
                  for z in zs for a in ang])
    faces = []
    for j in range(n_up - 1):
        for i in range(n_around):
            a = j * n_around + i
            b = j * n_around + (i + 1) % n_around
            faces.append([a, b, b + n_around, a + n_around])
    return V, *_pack(faces)
