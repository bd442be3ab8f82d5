# The words people use for the actions, objects and places of robocap's simulated home.
#
# The caption grammar (robocap_sim.captions) writes its crowd-like captions with these phrases, and the caption
# parser (robocap_data.language.parser) reads any caption back into (action, object, place) with them. For your own
# robot, copy this file, name your objects and places, and pass it to the tools that score or import captions
# (--vocabulary FILE); entries of a user file extend or replace the ones here (see robocap_data.language.vocabulary).
#
# actions:   action kind -> every verb form that names it (phrases of several words are matched as a whole).
#            The grammar's verbs are its own; these lists are only read, so a new form changes no dataset.
# objects:   object name -> {phrases: noun phrases without article, the first canonical (the grammar writes
#            them); also: paraphrases people use that the parser reads and the grammar never writes}.
#            A bare list is the same as {phrases: [...]}.
# places:    place name  -> {phrases: precise noun phrases, first canonical; vague: less precise names (a room for
#            a surface) that crowd workers also use; also: read, never written}.
# negations: words that negate what a caption says ("the robot did not drop the cup"); a caption with one is
#            graded wrong (robocap_data.language.parser: the strict rules).

actions:
  bring: [bring, brings, brought, bringing, get, gets, got, getting, gotten, fetch, fetches, fetched, fetching,
          carry, carries, carried, carrying, deliver, delivers, delivered, delivering, hand me, handed me,
          pass me, passed me, handed, handing, hand it, hands it, hand over, hands over, hand you, hands you,
          hands me, give me, gives me, gave me, giving me, give it, gave it, gave you, give you, pass it,
          passed it, retrieve, retrieves, retrieved, retrieving]
  put: [put, puts, putting, place, places, placed, placing, set, sets, setting, lay, lays, laid, laying,
        leave, leaves, leaving, deposit, deposits, deposited, depositing, stand,
        stood]
  pick_up: [pick, picks, picked, picking, grab, grabs, grabbed, grabbing, take, takes, took, taken, taking,
            lift, lifts, lifted, lifting, grasp, grasps, grasped, grasping, raise, raised,
            seize, seized]
  drop: [drop, drops, dropped, dropping, fall, falls, fell, falling, fallen, let go, lets go, letting go,
         toss, tossed, throw down, threw down]
  go_to_see: [see, sees, saw, seen, seeing, look, looks, looked, looking, check, checks, checked, checking,
              inspect, inspects, inspected, inspecting, take a look, takes a look, took a look, taking a look,
              taken a look, have a look, has a look, had a look, having a look, visit, visits, visited,
              view, viewed, observe, observed, examine, examined, peek, peeked, glance, glanced, watch,
              watched]

objects:
  toy_dog:
    phrases: [toy dog, dog toy, stuffed dog]
    also: [plush dog, plush toy, plush puppy, plushie, soft toy, stuffed animal, stuffed toy, toy puppy, puppy,
           dog, teddy dog, cuddly dog]
  teapot:
    phrases: [teapot, tea pot, white teapot]
    also: [pot, white pot, kettle, tea kettle]
  cup:
    phrases: [cup, blue cup, mug]
    also: [blue mug, coffee cup, coffee mug, beaker, tumbler]
  sauce_bottle:
    phrases: [sauce bottle, bottle of sauce, sauce]
    also: [bottle, red bottle, ketchup bottle, ketchup, hot sauce, condiment, sauce jar]
  apple:
    phrases: [apple, green apple, fruit]
    also: [green fruit, piece of fruit]
  can:
    phrases: [can, tin can, drink can]
    also: [tin, soda can, can of soda, yellow can, drinks can, soda, beer can, can of beer]
  ornament:
    phrases: [ornament, purple ornament, decoration]
    also: [figurine, figure, statuette, statue, trinket, knick knack, purple figure]
  blocks:
    phrases: [blocks, toy blocks, building blocks]
    also: [block, cube, cubes, toy block, building block, orange block, orange cube, wooden blocks, bricks]

places:
  living_room_floor:
    phrases: [living room floor, floor of the living room, floor]
    vague: [living room, room]
    also: [ground, rug, carpet, lounge floor, lounge]
  table:
    phrases: [table, dining table, table top]
    vague: [dining room, table area]
    also: [tabletop, dinner table, kitchen table, desk]
  kitchen_counter:
    phrases: [kitchen counter, counter, kitchen worktop]
    vague: [kitchen]
    also: [worktop, countertop, counter top, work surface, bench top]
  bedroom_shelf:
    phrases: [bedroom shelf, shelf in the bedroom, shelf]
    vague: [bedroom]
    also: [shelves, bookshelf, book shelf, shelving, shelf unit]

negations: [not, never, "no", nothing, nobody, neither, nor, cannot, can't, cant, didn't, didnt, don't, dont,
            doesn't, doesnt, won't, wont, wouldn't, couldn't, couldnt, shouldn't, isn't, wasn't, weren't,
            aren't, hasn't, haven't, hadn't, failed, fails, fail, failing, unable, instead of, refused, refuses]
