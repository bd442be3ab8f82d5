# The words people use for the actions, objects and places of robocap's simulated home.
#
# The caption grammar (robocap_sim.captions) writes its crowd-like captions with these phrases, and the caption
# parser (robocap_data.language.parser) reads any caption back into (action, object, place) with them. For your own
# robot, copy this file, name your objects and places, and pass it to the tools that score or import captions
# (--vocabulary FILE); entries of a user file extend or replace the ones here (see robocap_data.language.vocabulary).
#
# actions:  action kind -> every verb form that names it (phrases of several words are matched as a whole).
# objects:  object name -> noun phrases without article; the first is the canonical one.
# places:   place name  -> {phrases: precise noun phrases, first canonical; vague: less precise names (a room for
#           a surface) that crowd workers also use}.

actions:
  bring: [bring, brings, brought, bringing, get, gets, got, getting, gotten, fetch, fetches, fetched, fetching,
          carry, carries, carried, carrying, deliver, delivers, delivered, delivering, hand me, handed me,
          pass me, passed me]
  put: [put, puts, putting, place, places, placed, placing, set, sets, setting, lay, lays, laid, laying]
  pick_up: [pick, picks, picked, picking, grab, grabs, grabbed, grabbing, take, takes, took, taken, taking,
            lift, lifts, lifted, lifting, grasp, grasps, grasped, grasping]
  drop: [drop, drops, dropped, dropping, fall, falls, fell, falling, fallen, let go, lets go, letting go]
  go_to_see: [see, sees, saw, seen, seeing, look, looks, looked, looking, check, checks, checked, checking,
              inspect, inspects, inspected, inspecting, take a look, takes a look, took a look, taking a look,
              taken a look, have a look, has a look, had a look, having a look, visit, visits, visited]

objects:
  toy_dog: [toy dog, dog toy, stuffed dog]
  teapot: [teapot, tea pot, white teapot]
  cup: [cup, blue cup, mug]
  sauce_bottle: [sauce bottle, bottle of sauce, sauce]
  apple: [apple, green apple, fruit]
  can: [can, tin can, drink can]
  ornament: [ornament, purple ornament, decoration]
  blocks: [blocks, toy blocks, building blocks]

places:
  living_room_floor:
    phrases: [living room floor, floor of the living room, floor]
    vague: [living room, room]
  table:
    phrases: [table, dining table, table top]
    vague: [dining room, table area]
  kitchen_counter:
    phrases: [kitchen counter, counter, kitchen worktop]
    vague: [kitchen]
  bedroom_shelf:
    phrases: [bedroom shelf, shelf in the bedroom, shelf]
    vague: [bedroom]
