# Default expert table of the `expert` part selector: (object, task) -> part.
#
# Matching is case-insensitive on normalised text: punctuation dropped, whitespace collapsed, the
# articles a/an/the removed, hyphens read as spaces. Entries may be literal phrases or fnmatch
# patterns (* any text, ? one character, [abc] one of). An exact phrase beats a pattern; otherwise
# the first entry in file order wins. `parts` lists each part's synonyms, so the answer can be
# mapped onto whatever names a capture's labels.json uses.
#
# It covers the objects of the simulated library; extend it with your own table
# (`{plugin: expert, table: my_table.yaml}`), whose entries take precedence.
version: 1
objects:
  - object: [bouquet of sunflowers, sunflower bouquet, sunflowers, bunch of sunflowers, "*sunflower*", "bouquet*"]
    parts:
      blossoms: [blossom, flower, flowers, flower head, flower heads, sunflower head, bloom, blooms, petals, head, heads]
      stems: [stem, stalk, stalks, flower stem, flower stems]
      leaves: [leaf, foliage]
    tasks:
      - task: [enjoy it, enjoy them, admire it, look at it, smell it, show it to someone, "enjoy *", "admire *", "smell *", "look at *"]
        part: blossoms
      - task: [put it into the vase, put it in a vase, place it in the vase, arrange it in a vase, trim it, cut it shorter,
               "put * in* vase", "place * in* vase", "arrange * vase", "trim *", "cut * short*"]
        part: stems
      - task: [remove the leaves, strip the leaves, pluck a leaf, check the leaves, "* leaves", "* leaf"]
        part: leaves

  - object: [mug, coffee mug, cup, coffee cup, tea cup, teacup, "*mug", "* cup"]
    parts:
      handle: [grip, ear]
      body: [cup, bowl, container, vessel, rim, wall]
    tasks:
      - task: [hang it on a hook, hand it over, hand it to someone, give it to someone, pass it,
               "hang * hook*", "hand * over*", "hand it to *", "give it to *", "pass it*"]
        part: handle
      - task: [fill it with coffee, pour coffee into it, drink from it, put it on the table, wash it,
               "fill *", "pour * into it", "drink *", "wash *", "put it on *", "place it on *"]
        part: body

  - object: [hammer, claw hammer, "*hammer"]
    parts:
      head: [hammer head, striking face, face, claw]
      handle: [grip, shaft, haft]
    tasks:
      - task: [hammer a nail, drive a nail, hit a nail, pull a nail, pound it, "* nail*", "hit *", "strike *", "pound *", "knock *"]
        part: head
      - task: [hand it over, hand it to someone, give it to someone, pass it, hang it on the wall,
               "hand * over*", "hand it to *", "give it to *", "pass it*", "hang *"]
        part: handle

  - object: [knife, kitchen knife, chef's knife, chefs knife, bread knife, "*knife"]
    parts:
      blade: [edge, cutting edge, knife blade]
      handle: [grip, hilt, knife handle]
    tasks:
      - task: [cut bread, slice bread, cut the vegetables, spread butter, "cut *", "slice *", "chop *", "spread *", "peel *", "dice *"]
        part: blade
      - task: [hand it over, hand it to someone, give it to someone, pass it, "hand * over*", "hand it to *", "give it to *", "pass it*"]
        part: handle

  - object: [screwdriver, flathead screwdriver, phillips screwdriver, "*screwdriver"]
    parts:
      tip: [bit, blade tip, head, driver tip, point]
      shaft: [blade, rod, stem, shank]
      handle: [grip, knob]
    tasks:
      - task: [tighten a screw, loosen a screw, drive a screw, turn a screw, "* screw*", "tighten *", "loosen *", "pry * open", "pry *"]
        part: tip
      - task: [stir the paint, stir it, reach into a narrow gap, "stir *", "reach into *"]
        part: shaft
      - task: [hand it over, hand it to someone, give it to someone, pass it, "hand * over*", "hand it to *", "give it to *", "pass it*"]
        part: handle

  - object: [spray bottle, sprayer, water sprayer, plant mister, mister, "*spray bottle", "*sprayer"]
    parts:
      trigger: [lever, handle trigger, spray trigger]
      nozzle: [spout, tip, head, sprayer head, spray nozzle]
      body: [bottle, container, reservoir, tank]
    tasks:
      - task: [spray the plants, spray water, water the plants, mist the plants, clean the window, "spray *", "mist *", "water *"]
        part: trigger
      - task: [aim it at the plant, point it at the window, adjust the spray, open the nozzle, "aim *", "point it *", "adjust *", "* nozzle"]
        part: nozzle
      - task: [refill it, fill it with water, hand it over, put it on the shelf, shake it,
               "refill *", "fill *", "hand * over*", "put it on *", "shake *"]
        part: body

  - object: [padlock, brass padlock, lock, "*padlock"]
    parts:
      body: [lock body, case]
      shackle: [loop, hoop, bow]
    tasks:
      - task: [hang it on the gate, lock the gate, hook it through the latch, "hang *", "lock the *", "hook *"]
        part: shackle
      - task: [hand it over, hand it to someone, give it to someone, pass it, unlock it, unlock it with the key,
               "hand * over*", "hand it to *", "give it to *", "pass it*", "unlock *"]
        part: body

  - object: [flashlight, torch, "*flashlight", "*torch"]
    parts:
      head: [lens, bezel, lamp]
      body: [barrel, grip, tube, handle]
    tasks:
      - task: [shine it at the wall, light the way, point it at the door, "shine *", "light *", "point it *"]
        part: head
      - task: [hold it, hand it over, hand it to someone, give it to someone, pass it, replace the batteries,
               "hold *", "hand * over*", "hand it to *", "give it to *", "pass it*", "* batteries"]
        part: body

  - object: [pen, ballpoint pen, ballpoint, "*pen"]
    parts:
      clip: [pocket clip]
      cap: [lid, top]
      barrel: [body, shaft]
    tasks:
      - task: [clip it to a pocket, clip it on, "clip *"]
        part: clip
      - task: [take the cap off, uncap it, put the cap on, "* cap *", "* cap", "uncap *"]
        part: cap
      - task: [write a note, hand it over, hold it, "write *", "hand * over*", "hold *"]
        part: barrel

  - object: [jar, pill jar, pill bottle, "*jar"]
    parts:
      seal: [tamper band, safety ring, band]
      lid: [cap, top, cover]
      body: [container, bottle]
    tasks:
      - task: [break the seal, tear off the seal, check the seal, "* seal", "* tamper band"]
        part: seal
      - task: [open it, close it, unscrew the lid, "open *", "close *", "unscrew *"]
        part: lid
      - task: [fill it, put it on the shelf, hand it over, "fill *", "put it on *", "hand * over*"]
        part: body

  - object: [radio, pocket radio, transistor radio, "*radio"]
    parts:
      antenna: [aerial, rod antenna]
      body: [case, housing]
    tasks:
      - task: [improve the reception, extend the antenna, "* reception", "extend *", "* antenna"]
        part: antenna
      - task: [put it on the shelf, hand it over, turn it on, "put it on *", "hand * over*", "turn it *"]
        part: body

  - object: [multimeter test probe, test probe, probe, multimeter probe, "*probe"]
    parts:
      tip: [needle, probe tip, point]
      handle: [grip, insulated handle]
    tasks:
      - task: [measure the voltage, touch the contact, test the circuit, "measure *", "touch *", "test *"]
        part: tip
      - task: [put it in the drawer, hand it over, hold it, "put it in *", "hand * over*", "hold *"]
        part: handle
