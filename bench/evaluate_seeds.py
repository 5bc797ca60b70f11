#!/usr/bin/env python3
"""`lidarcal evaluate` on simulated runs with exact truth: for each profile and seed, simulate,
calibrate, then evaluate with the truth as a candidate and the sensitivity curves taken about
the truth. Per lidar and metric (point-to-plane, free-space conflict), on every axis whose curve
is not flat: is the truth scored better than the moves of 0.5 deg / 1 cm along it (both signs)
with a confidence of at least 95%? And is the point-to-plane curve's minimum within 0.1 deg /
5 mm of the truth on the axes it pins?

  bench/evaluate_seeds.py --bin target/release/lidarcal --out /tmp/evs \
      --profile legged:tunnel --profile handheld:tunnel --profile wheeled:hall --seeds 4501-4510
"""
import argparse, json, os, shutil, subprocess, sys, time

def seeds(text):
    out = []
    for part in text.split(','):
        if '-' in part:
            a, b = part.split('-')
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out

def run(cmd):
    t0 = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.stderr.write(' '.join(cmd) + '\n' + p.stdout + p.stderr)
        return None
    return time.time() - t0

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--bin', required=True)
    ap.add_argument('--out', required=True)
    ap.add_argument('--profile', action='append', required=True, help='PROFILE:WORLD')
    ap.add_argument('--seeds', required=True)
    ap.add_argument('--duration', default='60')
    ap.add_argument('--keep', action='store_true', help='keep the simulated scans')
    ap.add_argument('--misses', type=int, default=40, help='list at most this many misses a profile')
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    step = {'x': 0.01, 'y': 0.01, 'z': 0.01, 'roll': 0.5, 'pitch': 0.5, 'yaw': 0.5}
    limit = {'x': 0.005, 'y': 0.005, 'z': 0.005, 'roll': 0.1, 'pitch': 0.1, 'yaw': 0.1}
    total = {}
    for prof in a.profile:
        profile, world = prof.split(':')
        for seed in seeds(a.seeds):
            base = os.path.join(a.out, f'{profile}_{world}_{seed}')
            sim, res, ev = base + '/sim', base + '/run', base + '/eval'
            if not os.path.exists(ev + '/evaluation.json'):
                shutil.rmtree(base, ignore_errors=True)
                t_sim = run([a.bin, 'simulate', '--out', sim, '--profile', profile, '--world', world,
                             '--duration', a.duration, '--seed', str(seed)])
                if t_sim is None:
                    continue
                lidars = sorted(d for d in os.listdir(sim) if os.path.isdir(os.path.join(sim, d)))
                cmd = [a.bin, 'calibrate', '--out', res, '--quiet']
                for l in lidars:
                    cmd += ['--lidar', f'{l}={sim}/{l}']
                t_cal = run(cmd)
                if t_cal is None:
                    continue
                t_ev = run([a.bin, 'evaluate', '--run', res, '--candidate', f'truth={sim}/truth.json',
                            '--sensitivity-about', 'truth', '--out', ev, '--quiet'])
                if t_ev is None:
                    continue
                with open(base + '/times.json', 'w') as f:
                    json.dump({'simulate': t_sim, 'calibrate': t_cal, 'evaluate': t_ev}, f)
                if not a.keep:
                    for l in lidars:
                        shutil.rmtree(os.path.join(sim, l), ignore_errors=True)
            e = json.load(open(ev + '/evaluation.json'))
            t = json.load(open(base + '/times.json'))
            key = f'{profile}:{world}'
            s = total.setdefault(key, {'cmp': 0, 'sure': 0, 'min': 0, 'min_ok': 0, 'flat': 0, 'axes': 0,
                                       'eval_s': [], 'misses': [], 'by_metric': {}})
            s['eval_s'].append(t['evaluate'])
            for lidar, l in e['lidars'].items():
                for axis, st in step.items():
                    ax = l['sensitivity'][axis]
                    s['axes'] += 1
                    for metric in ['point_to_plane_rms_m', 'free_space_conflict_share']:
                        c = ax['metrics'][metric]
                        if c['flat']:
                            if metric == 'point_to_plane_rms_m':
                                s['flat'] += 1
                            continue
                        for sign in (-1, 1):
                            i = min(range(len(ax['offsets'])), key=lambda k: abs(ax['offsets'][k] - sign * st))
                            w = c['worse_than_estimate'][i]
                            s['cmp'] += 1
                            tally = s['by_metric'].setdefault(metric, [0, 0])
                            tally[1] += 1
                            if w is not None and w >= 0.95:
                                s['sure'] += 1
                                tally[0] += 1
                            else:
                                s['misses'].append(f'{seed} {lidar} {axis} {metric[:12]} {sign:+d}: {w}')
                    c = ax['metrics']['point_to_plane_rms_m']
                    if not c['flat'] and c['minimum'] is not None:
                        s['min'] += 1
                        if abs(c['minimum']) <= limit[axis]:
                            s['min_ok'] += 1
                        else:
                            s['misses'].append(f'{seed} {lidar} {axis} minimum {c["minimum"]:+.4f}')
            print(f'{key} seed {seed}: evaluate {t["evaluate"]:.1f} s', flush=True)
    for key, s in total.items():
        ev = sorted(s['eval_s'])
        print(f'\n{key}: {len(ev)} runs, evaluate median {ev[len(ev)//2]:.1f} s')
        print(f'  truth better than 0.5 deg / 1 cm with >= 95%: {s["sure"]} of {s["cmp"]} comparisons '
              f'({100.0 * s["sure"] / max(1, s["cmp"]):.1f}%) on axes not flat')
        for metric, (sure, cmp) in sorted(s['by_metric'].items()):
            print(f'    {metric}: {sure} of {cmp} ({100.0 * sure / max(1, cmp):.1f}%)')
        print(f'  point-to-plane flat on {s["flat"]} of {s["axes"]} axes')
        print(f'  point-to-plane minimum within 0.1 deg / 5 mm of the truth: {s["min_ok"]} of {s["min"]}')
        for m in s['misses'][:a.misses]:
            print('   miss:', m)

if __name__ == '__main__':
    main()
