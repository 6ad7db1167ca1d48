# Open Job Description job template: render every scene of a folder in Shards parallel tasks,
# then the contact sheet of all of them (see farm/README.md).
#
#   openjd check farm/openjd/batch/template.yaml
#   openjd run farm/openjd/batch/template.yaml \
#     -p SceneDir=$PWD/scenes/photos -p OutputDir=$PWD/out -p Shards=4
#
# Every shard runs with --skip-existing: rerunning the job renders only the scenes whose image
# is missing or was rendered from other sources or settings.
specificationVersion: jobtemplate-2023-09
name: "soltex batch {{RawParam.SceneDir}}"
description: >
  Renders every scene (*.stx) of SceneDir into OutputDir. The scenes, in soltex batch's
  order, are split into Shards contiguous balanced parts, one task each; the ContactSheet step
  then writes OutputDir/contact-sheet.png from the rendered images.
parameterDefinitions:
- name: SceneDir
  type: PATH
  objectType: DIRECTORY
  dataFlow: IN
  description: The folder of scenes (*.stx, not recursive).
  userInterface:
    control: CHOOSE_DIRECTORY
    label: Scene folder
- name: OutputDir
  type: PATH
  objectType: DIRECTORY
  dataFlow: OUT
  description: The folder that receives the images and the contact sheet (created if missing).
  userInterface:
    control: CHOOSE_DIRECTORY
    label: Output folder
- name: Shards
  type: INT
  default: 4
  minValue: 1
  maxValue: 10000
  description: How many tasks share the scenes. A shard left without a scene does nothing.
- name: Size
  type: STRING
  default: ""
  description: WxH overriding every scene's resolution; empty keeps each scene's.
- name: Antialias
  type: INT
  default: 0
  minValue: 0
  maxValue: 8
  description: N×N samples per pixel overriding each scene's antialias; 0 keeps the scene's.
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
    - name: Shard
      type: INT
      range: "1-{{Param.Shards}}"
  script:
    actions:
      onRun:
        command: bash
        args:
        - "{{Task.File.Soltex}}"
        - "{{Param.Soltex}}"
        - "{{Param.SceneDir}}"
        - "{{Param.OutputDir}}"
        - "{{Param.Size}}"
        - "{{Param.Antialias}}"
        - --shard
        - "{{Task.Param.Shard}}/{{Param.Shards}}"
        - --skip-existing
        - --no-contact-sheet
    embeddedFiles:
    - name: Soltex
      type: TEXT
      data: &soltex |
        # Runs: SOLTEX DIR OUTDIR SIZE AA [FLAG…] as
        #   SOLTEX batch DIR -o OUTDIR [--size SIZE] [--aa AA] FLAG…
        # leaving out the pixel flags the job did not set (empty SIZE, AA 0). soltex's exit
        # code is the task's: 1 is worth a retry, 2 (a scene or usage error) never is.
        set -euo pipefail
        soltex=$1 dir=$2 out=$3 size=$4 aa=$5
        shift 5
        args=(batch "$dir" -o "$out")
        if [ -n "$size" ]; then args+=(--size "$size"); fi
        if [ "$aa" != 0 ]; then args+=(--aa "$aa"); fi
        exec "$soltex" "${args[@]}" "$@"
- name: ContactSheet
  dependencies:
  - dependsOn: Render
  script:
    actions:
      onRun:
        command: bash
        args:
        - "{{Task.File.Soltex}}"
        - "{{Param.Soltex}}"
        - "{{Param.SceneDir}}"
        - "{{Param.OutputDir}}"
        - "{{Param.Size}}"
        - "{{Param.Antialias}}"
        - --contact-sheet-only
    embeddedFiles:
    - name: Soltex
      type: TEXT
      data: *soltex
