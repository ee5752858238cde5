#!/usr/bin/env python3
"""tools/instance_openings_eval.py on a hand-made wall: which instances are the wall's.

One 4 m wall at y = 0 facing the room (+y), a model door on it at u 1-2 m. A door instance
0.55 m behind the face (the back of an alcove, as ScanNet 0451's north door) is that wall's
door and matches; the same instance 0.55 m in front, in the room, is on no wall.
usage: test_instance_openings_eval.py REPO_ROOT
"""
import json, os, subprocess, sys, tempfile


def run(root, door_y):
    with tempfile.TemporaryDirectory() as d:
        wall = {'id': 'R1.W1', 'kind': 'wall', 'plane': {'normal': [0, 1, 0], 'd': 0},
                'grid': {'origin': [0, 0, 0], 'u': [1, 0, 0], 'v': [0, 0, 1], 'cell': 0.05, 'width': 80, 'height': 50},
                'openings': [{'id': 'O1', 'kind': 'door', 'rect_uv': [1.0, 0.0, 2.0, 2.0], 'width': 1.0, 'height': 2.0}]}
        json.dump({'rooms': [{'id': 'R1', 'surfaces': [wall]}]}, open(d + '/model.json', 'w'))
        with open(d + '/cloud.txt', 'w') as f:
            f.write('# x y z r g b sem20 instance\n')
            for i in range(21):
                for k in range(41):
                    f.write(f'{1.0 + i * 0.05:.3f} {door_y:.3f} {k * 0.05:.3f} 0 0 0 8 5\n')
        r = subprocess.run([sys.executable, os.path.join(root, 'tools', 'instance_openings_eval.py'), d + '/model.json', d + '/cloud.txt'],
                           capture_output=True, text=True, check=True)
        return json.loads(r.stdout.strip().splitlines()[-1])


def main():
    root = sys.argv[1]
    behind, front = run(root, -0.55), run(root, 0.55)
    ok = behind['matched'] == 1 and behind['recall'] == 1.0 and front['matched'] == 0 and front['truth'] == 1
    print('behind', behind, '\nin front', front)
    sys.exit(0 if ok else 1)


if __name__ == '__main__':
    main()
