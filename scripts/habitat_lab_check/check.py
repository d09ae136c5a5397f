"""Loads a dataset ferret wrote (`ferret episodes generate SUITE --out DIR`) with habitat-lab's
own ObjectNavDatasetV1 and checks episode count, categories, goals and view points against
the files. Usage: check.py DIR SPLIT. Exit 1 on any difference."""
import glob
import gzip
import json
import os
import sys
import warnings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import standin  # noqa: E402,F401  (before habitat)

warnings.filterwarnings("ignore")
from habitat.datasets.object_nav.object_nav_dataset import ObjectNavDatasetV1  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

root, split = sys.argv[1], sys.argv[2]
config = OmegaConf.create(
    {
        "type": "ObjectNav-v1",
        "split": split,
        "data_path": os.path.join(root, "{split}.json.gz"),
        "scenes_dir": root,
        "content_scenes": ["*"],
    }
)
dataset = ObjectNavDatasetV1(config)

written = []
for path in sorted(glob.glob(os.path.join(root, "content", "*.json.gz"))):
    with gzip.open(path, "rt") as f:
        written.append(json.load(f))

problems = []
episodes = [e for w in written for e in w["episodes"]]
if len(dataset.episodes) != len(episodes):
    problems.append(f"habitat-lab read {len(dataset.episodes)} episodes, ferret wrote {len(episodes)}")
by_scene = {}
for e in dataset.episodes:
    by_scene.setdefault(os.path.basename(e.scene_id), []).append(e)
view_points = 0
for w in written:
    for i, mine in enumerate(w["episodes"]):
        scene = os.path.basename(mine["scene_id"])
        theirs = by_scene.get(scene, [])
        if i >= len(theirs):
            problems.append(f"{scene}: episode {i} missing")
            continue
        e = theirs[i]
        if e.object_category != mine["object_category"]:
            problems.append(f"{scene}:{i}: category {e.object_category} != {mine['object_category']}")
        if list(e.start_position) != mine["start_position"]:
            problems.append(f"{scene}:{i}: start {e.start_position} != {mine['start_position']}")
        goals = w["goals_by_category"][f"{scene}_{mine['object_category']}"]
        if [g.object_id for g in e.goals] != [g["object_id"] for g in goals]:
            problems.append(f"{scene}:{i}: goal ids differ")
        for g, gw in zip(e.goals, goals):
            if g.object_category != gw["object_category"]:
                problems.append(f"{scene}:{i}: goal {g.object_id} category differs")
            got = [(list(v.agent_state.position), v.iou) for v in g.view_points]
            want = [(v["agent_state"]["position"], v["iou"]) for v in gw["view_points"]]
            if got != want:
                problems.append(f"{scene}:{i}: goal {g.object_id} view points differ")
            view_points += len(got)
if set(dataset.category_to_task_category_id) != {"chair", "bed", "plant", "toilet", "tv_monitor", "sofa"}:
    problems.append(f"categories {dataset.category_to_task_category_id}")

for p in problems:
    print("habitat-lab check:", p, file=sys.stderr)
print(
    f"habitat-lab check: {len(dataset.episodes)} episodes of {len(by_scene)} scenes, "
    f"{view_points} goal view points read by ObjectNavDatasetV1: "
    + ("all agree" if not problems else f"{len(problems)} differences")
)
sys.exit(1 if problems else 0)
