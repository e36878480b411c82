# Your own writing (README, "Your own writing"): pass this file with --configfile, e.g.
#   uv run snakemake results/sim/hello/object_rich.csv --configfile examples/my_text.yaml
#   uv run snakemake results/sim/house/hand_rich.csv --configfile examples/my_text.yaml
#   uv run rich-ocp simulate --path gram --config configs/config.yaml --config examples/my_text.yaml
# A `paths:` list replaces the default one: triangle and logo are kept here so that the
# default figures still have their paths.
paths:
  - name: triangle
    kind: triangle
    side_mm: 20.0
  - name: logo
    kind: logo
  - name: hello          # text in a Hershey single-stroke font (a wrong font name lists the available ones)
    kind: text
    text: hello
    font: cursive
    height_mm: 8.0
  - name: gram           # 12 mm is too wide for the +-15 mm writing area: fit scales it down (logged)
    kind: text
    text: gram
    font: cursive
    height_mm: 12.0
    fit: true
  - name: fox            # a sentence wrapped in lines of 3 mm letters inside the writing area (79 s of writing)
    kind: text
    text: the quick brown fox jumps over the lazy dog
    height_mm: 3.0
    wrap: true
  - name: house          # an SVG drawing, relative to the repository root
    kind: svg
    file: examples/house.svg
    width_mm: 20.0
