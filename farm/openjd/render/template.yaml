# Open Job Description job template: render a soltex animation as chunks of frames × tiles,
# then stitch each frame's tiles (see farm/README.md).
#
#   openjd check farm/openjd/render/template.yaml
#   openjd run farm/openjd/render/template.yaml \
#     -p Scene=$PWD/scenes/anim/orange-turn.stx -p OutputDir=$PWD/out -p Frames=1-48 \
#     -p TileColumns=2 -p TileRows=2
#
# Every task runs with --skip-existing, so rerunning the job after a crash, a kill or a failed
# task re-renders only the tiles and frames that are not on disk with the right fingerprint.
specificationVersion: jobtemplate-2023-09
extensions:
- TASK_CHUNKING
name: "soltex render {{RawParam.Scene}}"
description: >
  Renders the frames Frames of Scene into OutputDir/OutputName. Each frame is cut into a grid
  of TileColumns × TileRows tiles (soltex's --tiles CxR); a Render task renders one tile of
  FramesPerTask consecutive frames, and the Stitch step assembles each frame from its tiles
  once every tile is done.
parameterDefinitions:
- name: Scene
  type: PATH
  objectType: FILE
  dataFlow: IN
  description: The scene file (.stx). Modules it `uses` must be readable beside it.
  userInterface:
    control: CHOOSE_INPUT_FILE
    label: Scene
    fileFilters:
    - label: soltex scenes
      patterns: ["*.stx"]
    - label: All files
      patterns: ["*"]
- name: OutputDir
  type: PATH
  objectType: DIRECTORY
  dataFlow: OUT
  description: The folder that receives the frames (created if missing).
  userInterface:
    control: CHOOSE_DIRECTORY
    label: Output folder
- name: OutputName
  type: STRING
  default: "frame-####.png"
  description: >
    The frames' file name inside OutputDir, .png or .exr. A run of # is replaced by the
    zero-padded frame number (its length is the width).
  minLength: 5
- name: Frames
  type: STRING
  description: >
    The frames to render, by index of the scene's `image;` statements: 7, 1-48, 1-100:5 or
    1,5,10-20. `soltex frames SCENE` prints the scene's full range.
  minLength: 1
- name: FramesPerTask
  type: INT
  default: 4
  minValue: 1
  description: How many consecutive frames one Render task renders (its chunk).
- name: TileColumns
  type: INT
  default: 1
  minValue: 1
  maxValue: 64
  description: >
    Columns of the tile grid (the C of soltex's --tiles CxR). Each tile of each chunk is a
    task; 1 column × 1 row renders whole frames, 1 column × R rows cuts R horizontal bands.
- name: TileRows
  type: INT
  default: 1
  minValue: 1
  maxValue: 64
  description: Rows of the tile grid (the R of soltex's --tiles CxR).
- name: Size
  type: STRING
  default: ""
  description: WxH overriding the scene's resolution; empty keeps the scene's.
- name: Antialias
  type: INT
  default: 0
  minValue: 0
  maxValue: 8
  description: N×N samples per pixel overriding the scene's antialias; 0 keeps the scene's.
- name: Set
  type: STRING
  default: ""
  description: Scene params to override, NAME=VALUE separated by spaces.
- name: Threads
  type: INT
  default: 0
  minValue: 0
  description: Render threads per task (0 = one per core of the worker).
- name: Soltex
  type: STRING
  default: soltex
  description: The soltex executable (a name found on PATH or a path).
  userInterface:
    control: HIDDEN
steps:
- name: Render
  parameterSpace:
    taskParameterDefinitions:
    - name: Frame
      type: CHUNK[INT]
      range: "{{Param.Frames}}"
      chunks:
        defaultTaskCount: "{{Param.FramesPerTask}}"
        rangeConstraint: CONTIGUOUS
    - name: TileRow
      type: INT
      range: "1-{{Param.TileRows}}"
    - name: TileColumn
      type: INT
      range: "1-{{Param.TileColumns}}"
    combination: "Frame * TileRow * TileColumn"
  script:
    actions:
      onRun:
        command: bash
        args:
        - "{{Task.File.Soltex}}"
        - "{{Param.Soltex}}"
        - render
        - "{{Param.Scene}}"
        - "{{Param.OutputDir}}/{{Param.OutputName}}"
        - "{{Param.Size}}"
        - "{{Param.Antialias}}"
        - "{{Param.Set}}"
        - "{{Param.TileColumns}}x{{Param.TileRows}}"
        - "{{Task.Param.TileColumn}}"
        - "{{Task.Param.TileRow}}"
        - --frames
        - "{{Task.Param.Frame}}"
        - --threads
        - "{{Param.Threads}}"
        - --skip-existing
        - --progress
        - openjd
    embeddedFiles:
    - name: Soltex
      type: TEXT
      data: &soltex |
        # Runs: SOLTEX COMMAND SCENE OUT SIZE AA SETS CxR COL ROW [FLAG…] as
        #   SOLTEX COMMAND SCENE -o OUT [--size SIZE] [--aa AA] [--set NAME=VALUE…]
        #     [--tiles CxR [--tile K]] FLAG…
        # leaving out the pixel flags the job did not set (empty SIZE and SETS, AA 0) and the
        # tiles of a 1x1 grid; K = (ROW - 1) × C + COL is soltex's row-major tile number (COL 0:
        # no --tile, for stitch). soltex's exit code is the task's: 1 is worth a retry, 2 (a
        # scene or usage error) never is.
        set -euo pipefail
        soltex=$1 command=$2 scene=$3 out=$4 size=$5 aa=$6 sets=$7 grid=$8 col=$9 row=${10}
        shift 10
        args=("$command" "$scene" -o "$out")
        if [ -n "$size" ]; then args+=(--size "$size"); fi
        if [ "$aa" != 0 ]; then args+=(--aa "$aa"); fi
        for s in $sets; do args+=(--set "$s"); done
        if [ "$grid" != 1x1 ]; then
            args+=(--tiles "$grid")
            if [ "$col" != 0 ]; then args+=(--tile "$(( (row - 1) * ${grid%x*} + col ))"); fi
        fi
        mkdir -p -- "$(dirname -- "$out")"
        exec "$soltex" "${args[@]}" "$@"
- name: Stitch
  dependencies:
  - dependsOn: Render
  parameterSpace:
    taskParameterDefinitions:
    - name: Frame
      type: CHUNK[INT]
      range: "{{Param.Frames}}"
      chunks:
        defaultTaskCount: "{{Param.FramesPerTask}}"
        rangeConstraint: CONTIGUOUS
  script:
    actions:
      onRun:
        command: bash
        args:
        - "{{Task.File.Soltex}}"
        - "{{Param.Soltex}}"
        - stitch
        - "{{Param.Scene}}"
        - "{{Param.OutputDir}}/{{Param.OutputName}}"
        - "{{Param.Size}}"
        - "{{Param.Antialias}}"
        - "{{Param.Set}}"
        - "{{Param.TileColumns}}x{{Param.TileRows}}"
        - "0"
        - "0"
        - --frames
        - "{{Task.Param.Frame}}"
        - --skip-existing
        - --remove-tiles
    embeddedFiles:
    - name: Soltex
      type: TEXT
      data: *soltex
