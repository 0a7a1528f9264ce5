# Matterport3D mpcat40 category names -> objnav. The six goals are those of the Habitat
# MP3D ObjectNav task that objnav has (chair, sofa, plant, bed, toilet, tv_monitor); the
# other 15 of its 21 (table, picture, cabinet, cushion, chest_of_drawers, sink, stool,
# towel, shower, bathtub, counter, fireplace, gym_equipment, seating, clothes) map to the
# nearest distractor class or to "other", so they block and occlude but are never goals.
chair: chair
sofa: couch
plant: potted plant
bed: bed
toilet: toilet
tv_monitor: tv
wall: wall
floor: floor
ceiling: ceiling
door: door frame
table: dining table
cabinet: cabinet
chest_of_drawers: cabinet
sink: sink
bathtub: bathtub
counter: counter
shelving: shelf
picture: picture
cushion: other
stool: stool
towel: other
shower: other
fireplace: other
gym_equipment: other
seating: other
clothes: other
window: other
curtain: other
stairs: other
mirror: mirror
column: other
lighting: other
beam: other
railing: other
blinds: other
board_panel: other
furniture: other
appliances: other
objects: other
misc: other
unlabeled: other
