# HM3D-Semantics raw object names (the third column of <scene>.semantic.txt) -> objnav.
# Goals follow the HM3D ObjectNav v2 challenge categories: chair, bed, plant, toilet,
# tv_monitor, sofa (here chair, bed, potted plant, toilet, tv, couch). Names not listed
# that are objnav categories keep their name; everything else becomes "other".
chair: chair
armchair: chair
office chair: chair
desk chair: chair
dining chair: chair
kitchen chair: chair
folding chair: chair
swivel chair: chair
rocking chair: chair
bar chair: chair
lounge chair: chair
recliner: chair
highchair: chair
computer chair: chair
easy chair: chair
sofa chair: chair
bed: bed
bunk bed: bed
bedframe: bed
plant: potted plant
plants: potted plant
potted plant: potted plant
flower pot: potted plant
decorative plant: potted plant
flowers: potted plant
flower: potted plant
toilet: toilet
tv: tv
television: tv
tv monitor: tv
monitor: tv
display: tv
sofa: couch
couch: couch
sofa set: couch
l-shaped sofa: couch
circular sofa: couch
sectional sofa: couch
wall: wall
floor: floor
ceiling: ceiling
door frame: door frame
door: door frame
table: dining table
dining table: dining table
kitchen table: dining table
sink: sink
kitchen sink: sink
refrigerator: refrigerator
fridge: refrigerator
cabinet: cabinet
kitchen cabinet: cabinet
bathroom cabinet: cabinet
shelf: shelf
shelves: shelf
bookshelf: shelf
desk: desk
bathtub: bathtub
bath: bathtub
counter: counter
kitchen counter: counter
stove: stove
oven and stove: stove
nightstand: nightstand
night stand: nightstand
rug: rug
carpet: rug
