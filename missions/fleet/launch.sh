#!/bin/bash
# launch.sh - a shoreside and N vehicles (MOOS-IvP's launch.sh conventions): ./launch.sh 10
# (the time warp), -j/--just_make to only write the targ_ files, --vehicles=N (default 2).
# The work is auvplume.fleet's (auvplume fleet --help).
args=()
for arg in "$@"; do
    case "$arg" in
        --vehicles=*) args+=(--vehicles "${arg#--vehicles=}") ;;
        *) args+=("$arg") ;;
    esac
done
exec python3 -m auvplume fleet "${args[@]}"
