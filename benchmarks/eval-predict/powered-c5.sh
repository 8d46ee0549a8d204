#!/bin/sh
# Session 22's runs of the powered evaluation of predict-coscan (five
# candidates, the default of a predicted world). RESUME=--resume goes on
# with a stopped run from its journal.
set -e
cd "$(dirname "$0")/../.."
B=benchmarks/eval-predict
target/release/aim eval --planners predict-coscan --maps procedural:medium:10..20,procedural:large:10..20,../shared/maps/ros/nav2_bringup,../shared/maps/ros/turtlebot3_navigation2 --robots 3,4,5 --episodes 1 --seed 0 --out $B/c5-shard-10-20 $RESUME
target/release/aim eval --planners predict-coscan --maps ../shared/maps/dungeon/test --robots 3,5 --episodes 1 --seed 0 --out $B/c5-dungeon-3-5 $RESUME
