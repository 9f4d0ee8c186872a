# PERIA-Bench generalization levels: what each level holds out, per domain and per task.
#
# Versioned with the envs: bump `version` whenever a change alters which episodes a level produces
# (results record the version they were produced with).  Read through `peria_envs.splits`;
# `tests/test_splits.py` proves that no training episode uses anything held out here.
#
# Levels
#   train  the training distribution (reset seeds 0 .. seed_limit-1, layout seed = reset seed)
#   L1     unseen placements: the training objects and phrasings, layout seeds offset by L1
#   L2     novel objects: held-out colors / letters-and-cases / shapes-and-textures
#   L3     novel combinations: held-out (template, attribute) pairings and held-out phrasings
#
# Attribute lists are ordered: envs draw from them with `rng.choice`, so reordering a list changes
# episodes (and needs a version bump).
#
# Version history
#   1  Letters training used every glyph of both cases; L2 held out colors only.
#   2  Letters L2 holds out one case of eight letters (upper-case J Q X Z, lower-case f k w y):
#      they left the train/L1/L3 `letters` lists, and every L2 Letters episode has at least one of
#      them.  Every letter keeps its other case in training, so all words stay spellable there.
#      Letters train/L1/L3 episodes changed (the glyph list they draw from is shorter); Blocks&Bowls
#      and VIMA episodes are unchanged.
version: 2

seeds:
  limit: 1000000          # reset seeds of every level must be < limit
  offsets: {train: 0, L1: 1000000, L2: 2000000, L3: 3000000}

domains:
  blocks_bowls:
    attributes:
      train: &bb_train
        colors: [blue, red, green, yellow, brown, gray, cyan]
      L1: *bb_train
      L2:
        # the held-out colors first, plus three training colors (so that tasks needing several
        # distinct colors can be sampled); every L2 episode uses at least one held-out color
        colors: [orange, purple, pink, white, blue, red, green]
      L3: *bb_train
    heldout:
      colors: [orange, purple, pink, white]

  letters:
    attributes:
      train: &letters_train
        # every glyph of the letter pool (lower-case l is not built: it reads as upper-case I)
        # except the held-out ones (heldout.letters): each letter keeps at least one case
        letters: [A, B, C, D, E, F, G, H, I, K, L, M, N, O, P, R, S, T, U, V, W, Y,
                  a, b, c, d, e, g, h, i, j, m, n, o, p, q, r, s, t, u, v, x, z]
        cases: [upper, lower]
        # gray is left out of the Letters palette (thin gray strokes barely stand out)
        colors: [blue, red, green, yellow, brown, cyan]
      L1: *letters_train
      L2:
        # the held-out glyphs first, then the training ones (all 51 glyphs); every L2 episode
        # plants at least one held-out glyph (tasks/letters.py: LettersEnv.plant_heldout)
        letters: [J, Q, X, Z, f, k, w, y,
                  A, B, C, D, E, F, G, H, I, K, L, M, N, O, P, R, S, T, U, V, W, Y,
                  a, b, c, d, e, g, h, i, j, m, n, o, p, q, r, s, t, u, v, x, z]
        cases: [upper, lower]
        colors: [orange, purple, pink, white, blue, red, green]
      L3: *letters_train
    heldout:
      colors: [orange, purple, pink, white]
      # version 2: one case of eight letters, novel at L2 (the other case stays in training, so
      # the Spell tasks, which compare case-insensitively, can spell every word in training).
      # Symmetry classes keep held-out members (vertical X w, horizontal X, central X Z); all
      # eight are consonants (y counts as one).
      # Side effect at L3: the held-out target word `www` (SpellCSConfName) needs three w's, and
      # only the two pool copies of W remain outside L2, so L3 never plants it (it draws another of
      # its L3 words; `www` stays an accepted answer).
      letters: [J, Q, X, Z, f, k, w, y]

  vima:
    attributes:
      train: &vima_train
        dragged_shapes: [letter_A, letter_E, letter_G, letter_M, letter_T, letter_V, block, cross,
                         triangle, flower, heart, ring, pentagon, l_shape]
        base_shapes: [bowl, frame, container]
        # VIMA's two texture sets: one for dragged objects, one for bases
        dragged_textures: [red, green, yellow, red and yellow stripe, polka dot, granite, tiger,
                           rainbow]
        base_textures: [blue, purple, cyan, green and blue stripe, checkerboard, wooden, tiles]
      L1: *vima_train
      L2:
        # novel shapes only; textures: the held-out ones first, then training ones of the same role
        dragged_shapes: [letter_R, diamond, hexagon, round, star]
        base_shapes: [pallet, pan]
        dragged_textures: [orange, pink, magma, red, green, yellow]
        base_textures: [brown, brick, swirl, blue, purple, cyan]
      L3:
        # training shapes, texture sets swapped: novel object-texture combinations
        dragged_shapes: [letter_A, letter_E, letter_G, letter_M, letter_T, letter_V, block, cross,
                         triangle, flower, heart, ring, pentagon, l_shape]
        base_shapes: [bowl, frame, container]
        dragged_textures: [blue, purple, cyan, green and blue stripe, checkerboard, wooden, tiles]
        base_textures: [red, green, yellow, red and yellow stripe, polka dot, granite, tiger,
                        rainbow]
    heldout:
      dragged_shapes: [letter_R, diamond, hexagon, round, star]
      base_shapes: [pallet, pan]
      dragged_textures: [orange, pink, magma, brown, brick, swirl]
      base_textures: [orange, pink, magma, brown, brick, swirl]

# Per task: `train` phrasings (the first is the env's TEMPLATE; train/L1/L2 always use it, so
# training instructions are unchanged), `L3` held-out paraphrases (same {placeholders}), and
# optionally `L3_pairs`: slot -> values that never fill that slot in training and always do at L3.
tasks:
  # ------------------------------------------------------------------ Blocks&Bowls
  MoveBlocktoArea:
    domain: blocks_bowls
    train: ["Move all the blocks to the {area}."]
    L3:
      - "Bring every block over to the {area}."
      - "Relocate each of the blocks into the {area}."
      - "Gather all blocks at the {area}."
    L3_pairs:
      # sides are training areas (StackColorBlockstoArea), never the target of this task
      area: [left side, right side, top side, bottom side]
  MoveColorBlocktoArea:
    domain: blocks_bowls
    train: ["Move all the {color} blocks to the {area}."]
    L3:
      - "Take every {color} block to the {area}."
      - "Bring every block that is {color} over to the {area}."
      - "Gather the {color} blocks at the {area}."
    L3_pairs:
      area: [left side, right side, top side, bottom side]
  MoveBlockinAreatoArea:
    domain: blocks_bowls
    train: ["Move all blocks in the {source} to the {target}."]
    L3:
      - "Take every block from the {source} and put it in the {target}."
      - "Relocate the blocks sitting in the {source} to the {target}."
      - "Empty the {source} by moving its blocks to the {target}."
  MoveSizeBlocktoCorner:
    domain: blocks_bowls
    train: ["Move all the {size} blocks to the {corner} corner."]
    L3:
      - "Put every {size} block in the {corner} corner."
      - "Bring each of the {size} blocks over to the {corner} corner."
      - "Gather the {size} blocks in the {corner} corner."
  StackAllBlocks:
    domain: blocks_bowls
    train: ["Stack all the blocks together."]
    L3:
      - "Build a single tower out of every block."
      - "Pile all of the blocks on top of one another."
      - "Put every block into one stack."
  StackBlocksOfSameSize:
    domain: blocks_bowls
    train: ["Stack all the blocks of the same size."]
    L3:
      - "Make one tower for each block size."
      - "Pile up the blocks so that equally sized ones share a stack."
      - "Group the blocks into stacks by size."
  StackBlocksOfSameColor:
    domain: blocks_bowls
    train: ["Stack all the blocks of the same color."]
    L3:
      - "Make one tower for each block color."
      - "Pile up the blocks so that blocks sharing a color form one stack."
      - "Group the blocks into stacks by color."
  StackBlocksInAlternateColors:
    domain: blocks_bowls
    train: ["Stack the blocks in alternate colors, starting with {color}."]
    L3:
      - "Build a tower whose colors alternate, with a {color} block at the bottom."
      - "Starting from a {color} block, stack the blocks so that the two colors take turns."
      - "Make one stack of alternating colors that begins with {color}."
  StackColorBlockstoArea:
    domain: blocks_bowls
    train: ["Stack all blocks of {category} color on the {side}."]
    L3:
      - "Build a tower on the {side} from every block with a {category} color."
      - "Pile the {category} colored blocks into one stack on the {side}."
      - "On the {side}, stack up all blocks whose color is {category}."
    L3_pairs:
      # training never asks for secondary colors (only green of them is a training color)
      category: [secondary]
  PutBlockInMatchingBowl:
    domain: blocks_bowls
    train: ["Put the blocks in the bowls with matching colors."]
    L3:
      - "Place each block in the bowl of its own color."
      - "Drop every block into the bowl that has the same color as the block."
      - "Match the blocks to the bowls by color."
  PutBlockInMismatchingBowl:
    domain: blocks_bowls
    train: ["Put the blocks in the bowls with mismatching colors."]
    L3:
      - "Place each block in a bowl of a different color."
      - "Drop every block into a bowl whose color differs from the block's."
      - "Put no block in a bowl of its own color; every block goes into a bowl."
  PutBlockinZonewithMatchingColor:
    domain: blocks_bowls
    train: ["Put blocks of the same color in the zone with matching color."]
    L3:
      - "Move each block into the zone that shares its color."
      - "Sort the blocks into the zones by matching their colors."
      - "Every block whose color has a zone goes into that zone."

  # ------------------------------------------------------------------ Letters
  SortVerticalSymmBlockstoArea:
    domain: letters
    train: ["Sort the vertically symmetrical letters to the bottom side."]
    L3:
      - "Move every letter that looks the same in a left-right mirror to the bottom side."
      - "Put all letters with a vertical axis of symmetry on the bottom side."
      - "Gather the letters that are symmetric about a vertical line at the bottom side."
  SortHorizontalSymmBlockstoArea:
    domain: letters
    train: ["Sort the horizontally symmetrical letters to the blank space."]
    L3:
      - "Move every letter that looks the same when flipped upside down to the empty area."
      - "Put all letters with a horizontal axis of symmetry in the free space."
      - "Gather the letters that are symmetric about a horizontal line in the empty area."
  SortCentralSymmBlockstoArea:
    domain: letters
    train: ["Sort the centrally symmetrical letters to the {corner} corner."]
    L3:
      - "Move every letter that looks the same after a half turn to the {corner} corner."
      - "Put all point-symmetric letters in the {corner} corner."
      - "Gather the letters that are unchanged by a 180 degree rotation in the {corner} corner."
  PutLettersAlphabeticalOrder:
    domain: letters
    train: ["Put the letters on the table in alphabetical order."]
    L3:
      - "Line up all the letters from A to Z."
      - "Arrange the letters in one row, sorted alphabetically."
      - "Order every letter on the table as in the alphabet."
  PutLettersRevAlphabeticalOrder:
    domain: letters
    train: ["Put the letters on the table in reverse alphabetical order."]
    L3:
      - "Line up all the letters from Z to A."
      - "Arrange the letters in one row, sorted backwards through the alphabet."
      - "Order every letter on the table in descending alphabetical order."
  SortConsLettersOrder:
    domain: letters
    train: ["Sort the consonants from all letters in order."]
    L3:
      - "Put the non-vowel letters in one alphabetical row."
      - "Line up every consonant on the table from A to Z."
      - "Pick out the consonants and arrange them alphabetically."
  SpellLongWords:
    domain: letters
    train: ["Spell a word that is as long as possible."]
    L3:
      - "Use the letters to write the longest word you can."
      - "Form the longest possible word from the letters on the table."
      - "Lay out a word with as many letters as the table allows."
  SpellCSConfName:
    domain: letters
    train: ["Spell out the name of a top CS conference."]
    L3:
      - "Use the letters to write the name of a leading computer science conference."
      - "Form the acronym of a major CS venue with the letters."
      - "Lay out the letters so that they name a top computer science conference."
    L3_pairs:
      # accepted in training but never the target: training scenes in which a word shorter than
      # the 4-8 letter target is spellable are rejected
      word: [uai, acl, kdd, www, rss, chi, fse, cav, ccs]
  SpellTransName:
    domain: letters
    train: ["Spell out the name of a common transportation."]
    L3:
      - "Use the letters to write the name of a common means of transport."
      - "Form the name of an everyday vehicle with the letters."
      - "Lay out the letters so that they name a common way to travel."
    L3_pairs:
      word: [car, bus, van, cab, jet]

  # ------------------------------------------------------------------ VIMA
  RearrangeObjtoGoal:
    domain: vima
    train: ["Rearrange objects to this setup {scene}."]
    L3:
      - "Move the objects so that the table looks like {scene}."
      - "Make the scene match this arrangement: {scene}."
      - "Put every object where it is in {scene}."
  RearrangeObjtoGoalthenRestore:
    domain: vima
    train: ["Rearrange objects to this setup {scene} and then restore."]
    L3:
      - "Make the table look like {scene}, then put everything back where it was."
      - "First arrange the objects as in {scene}, afterwards return them to their original places."
      - "Match the arrangement {scene} and then undo it."
  SweepNoExceedCons:
    domain: vima
    train: ["Sweep {quantity} {object} into {bounds} without exceeding {constraint}."]
    L3:
      - "Push {quantity} {object} into {bounds}, staying within {constraint}."
      - "Using the spatula, move {quantity} {object} into {bounds} but do not go past {constraint}."
      - "Without crossing {constraint}, sweep {quantity} {object} into {bounds}."
  SweepNoTouchCons:
    domain: vima
    train: ["Sweep {quantity} {object} into {bounds} without touching {constraint}."]
    L3:
      - "Push {quantity} {object} into {bounds}, keeping clear of {constraint}."
      - "Using the spatula, move {quantity} {object} into {bounds} but never contact {constraint}."
      - "Without making contact with {constraint}, sweep {quantity} {object} into {bounds}."
  PutSameTextfromGoal:
    domain: vima
    train: ["Put all objects with the same texture as {base} into it."]
    L3:
      - "Move every object that shares the texture of {base} into it."
      - "Place the objects whose texture matches {base} inside it."
      - "Gather all objects textured like {base} in it."
  PutSameShapefromGoal:
    domain: vima
    train: ["Put all objects with the same shape as {base} into it."]
    L3:
      - "Move every object that shares the shape of {base} into it."
      - "Place the objects whose shape matches {base} inside it."
      - "Gather all objects shaped like {base} in it."
  FollowMotionObj:
    domain: vima
    train: ["Follow this motion for {object}: {frames}."]
    L3:
      - "Move {object} along the path shown in {frames}."
      - "Make {object} go through the positions in {frames}."
      - "Repeat the motion of {frames} with {object}."
  StackObjFollow:
    domain: vima
    train: ["Stack objects in this order {frames}."]
    L3:
      - "Build the stack shown step by step in {frames}."
      - "Pile the objects up in the sequence given by {frames}."
      - "Follow {frames} to stack the objects one on another."
